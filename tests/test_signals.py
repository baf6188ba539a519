import numpy as np
import pytest

from wcopt.errors import SpecError
from wcopt.signals import command_signal, fault_signal

T = np.arange(0, 10.001, 0.5)


def test_step_and_doublet():
    u = command_signal("step", T, amplitude=2.0, onset_s=1.0)[0]
    assert u[T < 1.0].max() == 0 and np.all(u[T >= 1.0] == 2.0)
    d = command_signal("doublet", T, amplitude=[1.0, -3.0], onset_s=1.0, width_s=2.0)
    assert d.shape == (2, T.size)
    assert d[0, T == 2.0] == 1.0 and d[0, T == 3.5] == -1.0 and d[0, T == 5.0] == 0.0
    assert d[1, T == 2.0] == -3.0


def test_samples_command_is_held():
    u = command_signal("samples", T, samples=[1.0, 2.0, 3.0], sample_times_s=[0.0, 2.0, 4.0])[0]
    assert u[T == 1.5] == 1.0 and u[T == 2.0] == 2.0 and u[T == 9.5] == 3.0


def test_fault_shapes():
    b = fault_signal("bias", T, 5.0, 5.0)[0]
    assert b[T == 4.5] == 0.0 and b[T == 5.0] == 5.0
    p = fault_signal("step", T, 5.0, 5.0, duration_s=2.0)[0]
    assert p[T == 6.5] == 5.0 and p[T == 7.0] == 0.0
    r = fault_signal("ramp", T, 31.0, 5.0, limit=40.0)[0]
    assert r[T == 6.0] == pytest.approx(31.0) and r[-1] == 40.0
    d = fault_signal("drift", T, 2.0, 5.0, time_constant_s=2.0)[0]
    assert d[T == 7.0] == pytest.approx(2.0 * (1 - np.exp(-1.0)))


def test_unknown_kinds_are_errors():
    with pytest.raises(SpecError, match="unknown fault kind"):
        fault_signal("jam", T, 1.0, 1.0)
    with pytest.raises(SpecError, match="unknown command kind"):
        command_signal("sweep", T)
