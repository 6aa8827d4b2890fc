import math
import pickle

import pytest

from guided_rl.guidance.schedules import (
    ConstantSchedule,
    CosineSchedule,
    ExponentialSchedule,
    LinearSchedule,
    make_schedule,
)


def test_linear_is_the_thesis_schedule():
    s = LinearSchedule(0.002)  # 1000 iterations, mixing until 500
    assert s(0) == 1.0
    assert s(250) == pytest.approx(0.5)
    assert s(500) == 0.0 and s(900) == 0.0
    assert LinearSchedule.until(500) == s


@pytest.mark.parametrize(
    "s", [LinearSchedule.until(100), ExponentialSchedule.until(100), CosineSchedule.until(100)]
)
def test_shapes_start_at_one_fall_monotonically_and_reach_zero_at_end(s):
    values = [s(k) for k in range(0, 130)]
    assert values[0] == 1.0
    assert all(b <= a for a, b in zip(values, values[1:]))
    assert s(100) == 0.0 and s(129) == 0.0
    assert 0.0 < s(50) < 1.0


def test_cosine_and_exponential_values():
    assert CosineSchedule(100)(50) == pytest.approx(0.5)
    assert ExponentialSchedule(0.1)(10) == pytest.approx(math.exp(-1))


@pytest.mark.parametrize(
    "factory, message",
    [
        (lambda: LinearSchedule(-0.1), "must be >= 0"),
        (lambda: ExponentialSchedule(-1.0), "must be >= 0"),
        (lambda: CosineSchedule(0), "positive"),
        (lambda: ConstantSchedule(2.0), r"\[0, 1\]"),
        (lambda: make_schedule("linaer", end=10), "unknown schedule"),
    ],
)
def test_bad_schedules_raise(factory, message):
    with pytest.raises(ValueError, match=message):
        factory()


def test_schedules_pickle_and_repr():
    s = make_schedule("linear", end=250)
    assert pickle.loads(pickle.dumps(s)) == s
    assert repr(s) == "LinearSchedule(decay=0.004)"
    assert make_schedule("linear", decay=0.5) == LinearSchedule(0.5)
