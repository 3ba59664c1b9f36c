"""MAVLink 2 signing on the SITL: signed peers accepted, unsigned / badly signed / replayed setpoints ignored and counted."""

import asyncio
import os

from quadfo_mav.mavlink import px4
from quadfo_mav.mavlink.codec import Codec
from sitl.peer import Peer, until
from sitl.server import Sitl, SitlOptions

KEY = os.urandom(32)


def test_signing_required():
    async def main():
        s = Sitl(SitlOptions(links=("udpin:127.0.0.1:0",), signing_key=KEY))
        await s.start()
        task = asyncio.create_task(s.run())
        url = f"udpout:127.0.0.1:{s.links[0].link.local_address[1]}"
        good = await Peer.open(url)
        good.link.codec.setup_signing(KEY)
        plain = await Peer.open(url, sysid=254)
        good.heartbeat()
        hb = await good.wait_for("HEARTBEAT")
        assert hb.get_signed()  # the vehicle signs what it sends
        assert (await good.command(px4.MAV_CMD_COMPONENT_ARM_DISARM, 1)).result == px4.MAV_RESULT_ACCEPTED
        # unsigned: ignored (no ack at all), counted
        plain.send(plain.mav.command_long_encode(1, 1, px4.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, px4.ARM_FORCE_MAGIC,
                                                 0, 0, 0, 0, 0))
        for i in range(5):
            plain.send(plain.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9))
        c = s.links[0].link.counters
        await until(lambda: c["sig_unsigned_rejected"] >= 6)
        assert s.autopilot.armed and s.autopilot.last_live_us is None
        # badly signed (wrong key)
        evil = Codec(254, 190)
        evil.setup_signing(bytes(32))
        good.link.send_frame(evil.encode(evil.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.9)))
        await until(lambda: c["sig_bad"] >= 1)
        # replayed: resend a frame that was already accepted
        frame = good.link.codec.encode(good.mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.5))
        good.link.send_frame(frame)
        await until(lambda: s.counters["setpoint_ok"] == 1)
        good.link.send_frame(frame)
        await until(lambda: c["sig_replayed"] >= 1)
        assert s.counters["setpoint_ok"] == 1
        sig = s.links[0].link.codec.signing_counters()
        assert sig["goodsig"] >= 3 and sig["badsig"] == 1 and sig["reject"] >= 8
        assert "signing:" in s.summary() and "sig_replayed" in s.summary()
        s.request_stop()
        await task
        await s.aclose()
        good.close()
        plain.close()

    asyncio.run(asyncio.wait_for(main(), 30))
