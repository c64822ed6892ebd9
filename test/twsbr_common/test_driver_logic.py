"""The plant driver's start-up decisions (twsbr_common.driver_logic), without ROS."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twsbr_common.driver_logic import (
    BARRIER_GRACE_S,
    DRAIN_S,
    PRIMING_PERIOD_S,
    Do,
    DriverLogic,
    DriverRules,
    LoopGate,
    Phase,
    missing_text,
)

TIMEOUT = 1.0
C0 = (3.0, -2.0)  # the command for sample 0 [N m]


def rules(**kw: object) -> DriverRules:
    base = dict(lockstep=True, stamped_commands=True, wait_for_answer=True,
                wait_for_recorder=False, command_timeout=TIMEOUT)
    base.update(kw)
    return DriverRules(**base)  # type: ignore[arg-type]


def primed(logic: DriverLogic, now: float = 0.0) -> float:
    """Graph ready from ``now``: sample 0 goes out after the grace; returns that time."""
    assert logic.on_watchdog(now, True) is Do.NOTHING
    t = now + logic.rules.grace
    assert logic.on_watchdog(t, True) is Do.PUBLISH_FIRST
    assert logic.phase is Phase.PRIMING
    return t


# ------------------------------------------------------------------------------------------
# Waiting for the graph.
def test_sample_0_goes_out_only_after_the_graph_was_ready_for_the_whole_grace():
    logic = DriverLogic(rules())
    assert logic.on_watchdog(0.0, False) is Do.NOTHING
    assert logic.on_watchdog(0.1, True) is Do.NOTHING
    assert logic.on_watchdog(0.1 + BARRIER_GRACE_S * 0.9, True) is Do.NOTHING
    assert logic.on_watchdog(0.2 + BARRIER_GRACE_S * 0.9, False) is Do.NOTHING  # a link went
    assert logic.on_watchdog(0.3 + BARRIER_GRACE_S, True) is Do.NOTHING  # grace starts again
    assert logic.phase is Phase.WAITING and logic.waiting_for() == ['the graph']
    assert logic.on_watchdog(0.3 + 2 * BARRIER_GRACE_S, True) is Do.PUBLISH_FIRST
    assert logic.accepts(0, 0)


def test_no_grace_starts_at_once_and_nothing_counts_before_sample_0():
    logic = DriverLogic(rules(grace=0.0))
    assert not logic.accepts(0, 0)
    assert logic.on_command(0.0, C0, 0, 0) is Do.NOTHING and logic.command is None
    assert logic.on_watchdog(0.0, True) is Do.PUBLISH_FIRST


# ------------------------------------------------------------------------------------------
# Lockstep, stamped commands (twsbr_sim).
def test_lockstep_steps_on_the_command_stamped_for_the_current_sample_only():
    logic = DriverLogic(rules())
    t = primed(logic)
    assert logic.on_command(t, (9.0, 9.0), 5, 0) is Do.NOTHING  # another sample's
    assert logic.command is None
    assert logic.on_command(t + 0.01, C0, 0, 0) is Do.STEP and logic.command == C0
    assert logic.phase is Phase.RUNNING and logic.waiting_for() == []
    assert logic.on_command(t + 0.02, (1.0, 1.0), 0, 5) is Do.NOTHING  # stale duplicate
    assert logic.on_command(t + 0.02, (1.0, 1.0), 5, 5) is Do.STEP


def test_lockstep_republishes_a_stalled_sample_after_command_timeout():
    logic = DriverLogic(rules())
    t = primed(logic)
    assert logic.on_watchdog(t + TIMEOUT * 0.9, True) is Do.NOTHING
    assert logic.on_watchdog(t + TIMEOUT * 1.1, True) is Do.RESEND_STALLED  # sample 0
    assert logic.republished
    assert logic.on_command(t + 1.2, C0, 0, 0) is Do.STEP  # stamped: no drain needed
    assert logic.on_watchdog(t + 1.2 + TIMEOUT * 0.9, True) is Do.NOTHING
    assert logic.on_watchdog(t + 1.2 + TIMEOUT * 1.1, True) is Do.RESEND_STALLED  # sample k


def test_lockstep_with_a_recorder_republishes_sample_0_until_recorder_ready():
    logic = DriverLogic(rules(wait_for_recorder=True))
    t = primed(logic)
    assert logic.on_command(t + 0.01, C0, 0, 0) is Do.NOTHING  # kept for later
    assert logic.waiting_for() == ['recorder_ready']
    assert logic.on_watchdog(t + PRIMING_PERIOD_S * 0.9, True) is Do.NOTHING
    assert logic.on_watchdog(t + PRIMING_PERIOD_S * 1.1, True) is Do.RESEND
    assert logic.on_recorder_ready(t + 0.3) is Do.STEP and logic.command == C0


def test_lockstep_recorder_first_then_the_command():
    logic = DriverLogic(rules(wait_for_recorder=True))
    t = primed(logic)
    assert logic.on_recorder_ready(t) is Do.NOTHING
    assert logic.on_command(t + 0.1, C0, 0, 0) is Do.STEP


# ------------------------------------------------------------------------------------------
# Lockstep, unstamped commands paired by count (MuJoCo plant).
def test_unstamped_lockstep_without_republication_steps_on_the_first_command():
    logic = DriverLogic(rules(stamped_commands=False))
    t = primed(logic)
    assert logic.on_command(t + 0.01, C0, None, 0) is Do.STEP
    assert logic.on_command(t + 0.02, (1.0, 2.0), None, 5) is Do.STEP


def test_unstamped_lockstep_drains_the_duplicates_of_a_republished_sample_0():
    logic = DriverLogic(rules(stamped_commands=False, wait_for_recorder=True))
    t = primed(logic)
    assert logic.on_watchdog(t + 0.25, True) is Do.RESEND  # recorder not ready yet
    assert logic.on_command(t + 0.26, C0, None, 0) is Do.NOTHING
    assert logic.on_recorder_ready(t + 0.27) is Do.NOTHING  # committed by the watchdog
    assert logic.on_command(t + 0.28, C0, None, 0) is Do.NOTHING  # the duplicate's answer
    assert 'dropping the duplicates' in logic.waiting_for()[0]
    assert logic.on_watchdog(t + 0.28 + DRAIN_S * 0.9, True) is Do.NOTHING
    assert logic.on_watchdog(t + 0.28 + DRAIN_S * 1.1, True) is Do.STEP
    assert logic.command == C0 and logic.phase is Phase.RUNNING


def test_unstamped_lockstep_never_republishes_after_sample_0():
    logic = DriverLogic(rules(stamped_commands=False))
    t = primed(logic)
    assert logic.on_command(t, C0, None, 0) is Do.STEP
    assert logic.on_watchdog(t + TIMEOUT * 1.1, True) is Do.WARN_STALLED
    assert logic.on_watchdog(t + TIMEOUT * 1.2, True) is Do.NOTHING  # once per timeout


# ------------------------------------------------------------------------------------------
# Real time: the primed round trip.
def test_realtime_starts_only_after_the_answer_and_a_command_after_it():
    logic = DriverLogic(rules(lockstep=False))
    t = primed(logic)
    assert logic.on_command(t + 0.01, (7.0, 7.0), None, 0) is Do.NOTHING  # before the answer
    assert logic.waiting_for()[0].startswith('control_effort stamped for sample 0')
    assert logic.on_answer(t + 0.02, 5_000_000, 0) is Do.NOTHING  # not sample 0's
    assert logic.on_watchdog(t + PRIMING_PERIOD_S * 1.1, True) is Do.RESEND  # keeps priming
    assert logic.on_answer(t + 0.3, 0, 0) is Do.RESEND  # answered: once more, at once
    assert logic.on_answer(t + 0.31, 0, 0) is Do.NOTHING
    assert logic.waiting_for() == ['a command after that (the actuation path)']
    assert logic.phase is Phase.PRIMING
    assert logic.on_command(t + 0.32, C0, None, 0) is Do.START_CLOCK
    assert logic.command == C0 and logic.phase is Phase.RUNNING
    assert logic.on_command(t + 0.33, (1.0, 1.0), None, 0) is Do.NOTHING  # now just held
    assert logic.command == (1.0, 1.0)
    assert logic.on_watchdog(t + 10.0, True) is Do.NOTHING  # the wall clock runs it now


def test_realtime_with_a_recorder_starts_on_a_command_after_recorder_ready():
    """Never on a command held from before: the actuation path's own watchdog may have
    replaced it with zero meanwhile (the ros2_control adapter's, 0.2 s)."""
    logic = DriverLogic(rules(lockstep=False, wait_for_recorder=True))
    t = primed(logic)
    logic.on_answer(t, 0, 0)
    assert logic.on_command(t + 0.01, C0, None, 0) is Do.NOTHING
    assert logic.waiting_for() == ['recorder_ready', 'a command after both (the actuation path)']
    assert logic.on_command(t + 0.5, (0.0, 0.0), None, 0) is Do.NOTHING  # a watchdog's zero
    assert logic.on_recorder_ready(t + 1.2) is Do.RESEND  # at once: a command follows
    assert logic.waiting_for() == ['a command after that (the actuation path)']
    assert logic.on_watchdog(t + 1.2 + PRIMING_PERIOD_S * 1.1, True) is Do.RESEND
    assert logic.phase is Phase.PRIMING
    assert logic.on_command(t + 1.21, C0, None, 0) is Do.START_CLOCK
    assert logic.command == C0


def test_priming_keeps_the_adapters_command_watchdog_fed():
    """Sample 0 goes out at least twice per default ``hold_timeout`` of the ros2_control
    adapter (each answer is a command), and well within the controller's estimate_timeout."""
    from twsbr_core.tunables import TUNABLES

    hold_timeout, estimate_timeout = (TUNABLES[n].default for n in ('hold_timeout',
                                                                    'estimate_timeout'))
    assert hold_timeout >= 2 * PRIMING_PERIOD_S
    assert estimate_timeout >= 4 * PRIMING_PERIOD_S


def test_realtime_without_the_graph_starts_right_after_sample_0():
    logic = DriverLogic(rules(lockstep=False, wait_for_answer=False, grace=0.0))
    assert logic.on_watchdog(0.0, True) is Do.PUBLISH_FIRST
    assert logic.on_watchdog(0.05, True) is Do.START_CLOCK
    assert logic.command is None


def test_finished_ignores_everything():
    logic = DriverLogic(rules())
    t = primed(logic)
    logic.on_command(t, C0, 0, 0)
    logic.finish()
    assert not logic.accepts(5, 5)
    assert logic.on_command(t + 1, (1.0, 1.0), 5, 5) is Do.NOTHING
    assert logic.on_watchdog(t + 100, True) is Do.NOTHING
    assert logic.on_recorder_ready(t + 100) is Do.NOTHING


EVENTS = st.lists(st.tuples(
    st.sampled_from(['watchdog', 'graph_lost', 'command', 'answer', 'answer_other',
                     'recorder']),
    st.floats(0.0, 0.4)), max_size=60)


@settings(max_examples=300, deadline=None)
@given(events=EVENTS, recorder=st.booleans())
def test_realtime_never_starts_before_answer_then_command(events, recorder):
    """Whatever order the events come in: START_CLOCK comes once, only on a command received
    after the stamped answer for sample 0 (and after recorder_ready if waited for)."""
    logic = DriverLogic(rules(lockstep=False, wait_for_recorder=recorder))
    now, answered_at, command_after, recorder_at, starts = 0.0, None, False, None, 0
    for kind, dt in events:
        now += dt
        if kind in ('watchdog', 'graph_lost'):
            do = logic.on_watchdog(now, kind == 'watchdog')
        elif kind == 'command':
            command_after = (answered_at is not None and logic.phase is not Phase.WAITING
                             and (not recorder or recorder_at is not None))
            do = logic.on_command(now, C0, None, 0)
        elif kind == 'answer':
            do = logic.on_answer(now, 0, 0)
            if logic.answered and answered_at is None:
                answered_at = now
        elif kind == 'answer_other':
            do = logic.on_answer(now, 5_000_000, 0)
        else:
            do = logic.on_recorder_ready(now)
            recorder_at = now
        if do is Do.START_CLOCK:
            starts += 1
            assert kind == 'command' and command_after
            assert not recorder or recorder_at is not None
        assert do not in (Do.STEP, Do.RESEND_STALLED, Do.WARN_STALLED)
    assert starts <= 1
    assert (starts == 1) == (logic.phase is Phase.RUNNING)


# ------------------------------------------------------------------------------------------
def test_missing_text_groups_the_links_by_node():
    assert missing_text([
        'the observer (subscriber of a)', 'the controller (publisher of b)',
        'the observer (publisher of c)', 'recorder_ready',
    ]) == ('the observer (subscriber of a, publisher of c); the controller (publisher of b); '
           'recorder_ready')


# ------------------------------------------------------------------------------------------
# The adapter's gate: zero effort until the loop is closed.
def test_gate_forwards_zero_until_an_answer_to_one_of_its_measurements():
    gate = LoopGate(hold=0.05)
    gate.measured(100)
    gate.measured(200)
    assert gate.command(0.0, (1.0, 2.0)) == []  # kept back for its answer
    assert gate.tick(0.04) == []
    assert gate.tick(0.06) == [LoopGate.ZERO]  # no answer in time: zeros
    assert gate.command(0.1, (3.0, 4.0)) == []
    assert gate.command(0.11, (5.0, 6.0)) == [LoopGate.ZERO]  # replaced: the older as zeros
    assert gate.answer(150) == [] and not gate.closed  # not one of our stamps
    assert gate.answer(200) == [(5.0, 6.0)] and gate.closed  # the same output: as it is
    assert gate.command(0.2, (7.0, 8.0)) == [(7.0, 8.0)]
    assert gate.tick(10.0) == [] and gate.zeroed == 2


def test_gate_answer_before_the_command_closes_it_too():
    gate = LoopGate()
    gate.measured(0)
    assert gate.answer(0) == [] and gate.closed
    assert gate.command(0.0, (1.0, 1.0)) == [(1.0, 1.0)]


def test_gate_remembers_only_its_last_measurements():
    gate = LoopGate(memory=3)
    for ns in range(5):
        gate.measured(ns)
    assert gate.answer(1) == [] and not gate.closed
    assert gate.answer(2) == [] and gate.closed


@settings(max_examples=200, deadline=None)
@given(st.lists(st.tuples(st.sampled_from(['measured', 'command', 'answer', 'tick']),
                          st.integers(0, 5), st.floats(0.0, 0.1)), max_size=40))
def test_gate_is_one_to_one_and_never_forwards_a_command_before_closing(events):
    gate = LoopGate(hold=0.05)
    now, commands, outputs, ours = 0.0, 0, [], set()
    for kind, ns, dt in events:
        now += dt
        if kind == 'measured':
            gate.measured(ns)
            ours.add(ns)
        elif kind == 'command':
            commands += 1
            was_closed = gate.closed
            out = gate.command(now, (float(commands), 1.0))
            assert all(o == LoopGate.ZERO for o in out) or was_closed
            outputs += out
        elif kind == 'answer':
            out = gate.answer(ns)
            assert not out or ns in ours
            outputs += out
        else:
            outputs += gate.tick(now)
    outputs += gate.tick(now + 1.0)
    assert len(outputs) == commands  # one output per command, in the end
    if not gate.closed:
        assert all(o == LoopGate.ZERO for o in outputs)


@pytest.mark.parametrize('lockstep', [True, False])
def test_waiting_for_names_what_is_missing(lockstep):
    logic = DriverLogic(rules(lockstep=lockstep, wait_for_recorder=True))
    primed(logic)
    text = ', '.join(logic.waiting_for())
    assert 'recorder_ready' in text
    assert ('the command for sample 0' in text) == lockstep
