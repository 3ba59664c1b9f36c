"""Re-record tests/data/offboard_flight/ (a short PTFSMC torque flight against the bundled SITL, in lockstep).

    python tests/data/make_offboard_flight.py

Only flight.tlog and config.yaml are kept: what `quadfo-mav replay` needs. Re-record when the controller or
its configuration changes on purpose (tests/test_offboard_replay.py then says the recording is out of date).
"""
import asyncio
import shutil
import sys
import tempfile
from pathlib import Path

from quadfo_mav.offboard.flight import plan_from_options
from quadfo_mav.offboard.session import run_flight

HERE = Path(__file__).resolve().parent / "offboard_flight"
DURATION_S = 1.5


async def main() -> int:
    plan = plan_from_options(connect=None, controller="ptfsmc", output="torque", duration_s=DURATION_S)
    with tempfile.TemporaryDirectory() as tmp:
        r = await run_flight(plan, Path(tmp) / "run", plots=False)
        if r.code != 0:
            print(f"flight failed: {r.reason}", file=sys.stderr)
            return 1
        HERE.mkdir(exist_ok=True)
        for f in ("flight.tlog", "config.yaml"):
            shutil.copy(r.out / f, HERE / f)
    print(f"recorded {HERE}: {r.summary['setpoints_sent']} setpoints")
    return 0


if __name__ == "__main__":
    sys.exit(asyncio.run(main()))
