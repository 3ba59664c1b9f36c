"""The landing judgement of a truth track (quadfo_mav/offboard/landings.py), on synthetic tracks."""
import numpy as np
import pytest

from quadfo_mav.offboard.landings import parse_seeds, touchdown_and_slide


def track(*segments):
    """Concatenated (n, x, y, z) straight segments, 10 ms apart."""
    pts = []
    for n, a, b in segments:
        pts.extend(np.linspace(a, b, n))
    p = np.array(pts, dtype=float)
    return np.arange(len(p)) * 0.01, p


def test_a_clean_landing_has_no_contact_and_no_slide():
    t, p = track((50, (0, 0, 0), (0, 0, 0.6)), (100, (0, 0, 0.6), (0.5, 0, 0.6)), (50, (0.5, 0, 0.6), (0.5, 0, 0)),
                 (20, (0.5, 0, 0), (0.5, 0, 0)))
    td, slide, contacts = touchdown_and_slide(t, p)
    assert t[197] <= td <= t[199] and slide == pytest.approx(0.0) and contacts == 0


def test_a_contact_in_flight_counts_and_the_slide_is_measured_from_the_last_touchdown():
    t, p = track((50, (0, 0, 0), (0, 0, 0.6)), (50, (0, 0, 0.6), (0, 0, 0)), (30, (0, 0, 0), (1.5, 0, 0)),
                 (50, (1.5, 0, 0), (1.5, 0, 0.6)), (50, (1.5, 0, 0.6), (1.5, 0, 0)), (20, (1.5, 0, 0), (1.5, 0.1, 0)))
    td, slide, contacts = touchdown_and_slide(t, p)
    assert contacts == 1 and slide == pytest.approx(0.1, abs=1e-9) and td > t[180]


def test_a_flight_that_never_left_the_ground_has_no_touchdown():
    t, p = track((50, (0, 0, 0), (0.2, 0, 0.1)))
    assert touchdown_and_slide(t, p) == (None, None, 0)


def test_seed_lists():
    assert parse_seeds("0-3,7") == [0, 1, 2, 3, 7] and parse_seeds("5") == [5]
    for bad in ("3-1", "a", "1-", ""):
        with pytest.raises(ValueError):
            parse_seeds(bad)


def test_seeds_campaign_stops_when_a_flight_is_interrupted(monkeypatch, tmp_path):
    """Ctrl-C or SIGTERM during ``fly --seeds`` ends the campaign (exit 130), instead of landing that flight and
    flying the next seed."""
    import argparse

    from quadfo_mav.commands import fly

    flown = []
    monkeypatch.setattr(fly, "_run_one", lambda a, echo=True: flown.append(a.seed) or 130)
    parser = argparse.ArgumentParser()
    fly.add_arguments(parser)
    args = parser.parse_args(["--seeds", "0-3", "--out", str(tmp_path)])
    assert fly.run(args) == 130
    assert flown == ["0"]
