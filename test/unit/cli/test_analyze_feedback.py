"""smc-tracker analyze: the tracking feedback of controller_state (no DDS)."""

from __future__ import annotations

import math
from pathlib import Path

import bagfactory as bf
import numpy as np
import pytest
from smc_tracker.analysis.feedback import feedback_summary, format_feedback
from smc_tracker.bag.run_data import RunData
from smc_tracker.cli.main import main as cli_main
from smc_tracker.interface import CONTROLLER_STATE_FIELDS


def _run(rows: list[dict[str, float]]) -> RunData:
    state = np.array([[r.get(f, 0.0) for f in CONTROLLER_STATE_FIELDS] for r in rows])
    return RunData(path='x', storage='mcap', topics={}, counts={}, odom_topic='odom',
                   reference_topic='reference', state_topic='controller_state',
                   state_fields=CONTROLLER_STATE_FIELDS, state=state, t0=10.0)


def test_feedback_summary_by_hand() -> None:
    rows = [{'t': 10.0, 'status': 1.0, 'cross_track': 9.0},          # waiting: not counted
            {'t': 10.1, 'cross_track': 0.3, 'along_track': -0.2, 'heading_error': 0.1},
            {'t': 10.2, 'cross_track': -0.4, 'along_track': 0.1, 'heading_error': -0.3},
            {'t': 10.3, 'cross_track': 0.0, 'goal_reached': 1.0}]
    fb = feedback_summary(_run(rows))
    assert fb is not None
    assert fb['cross_track_rms_m'] == pytest.approx(math.sqrt((0.09 + 0.16) / 3))
    assert fb['cross_track_max_m'] == pytest.approx(0.4)
    assert fb['along_track_max_m'] == pytest.approx(0.2)
    assert fb['heading_error_max_rad'] == pytest.approx(0.3)
    assert fb['goal_reached_s'] == pytest.approx(0.3) and fb['rows'] == 3.0
    line = format_feedback(fb, 'run')
    assert 'cross-track RMS 0.2887 m, max 0.4 m' in line and 'reached at 0.300 s' in line
    old = _run(rows)
    old.state_fields = tuple(f for f in CONTROLLER_STATE_FIELDS if f != 'cross_track')
    assert feedback_summary(old) is None   # a bag recorded without the feedback fields


def test_analyze_prints_the_feedback(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run, _ = bf.simulated_run(duration=0.5, dt=0.01)
    bag = bf.write_bag(tmp_path / 'bag', bf.run_messages(run), 'mcap')
    assert cli_main(['analyze', str(bag)]) == 0
    out = capsys.readouterr().out
    assert 'bag: tracking feedback (controller_state, ' in out and 'goal not reached' in out
