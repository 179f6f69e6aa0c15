"""Bad Config / Params input fails at construction with a ValueError that names the
field, the offending value and the allowed range."""
import math

import numpy as np
import pytest

from mjxswarm import Config, Params


def _raises(make, field, value, allowed_word):
    with pytest.raises(ValueError) as err:
        make()
    text = str(err.value)
    assert field in text, text
    assert value in text, text
    assert allowed_word in text, text
    return text


# --- Config -------------------------------------------------------------------------

@pytest.mark.parametrize("field", ["n_robots", "n_events", "n_colours", "camera_width",
                                   "camera_height", "contact_iterations"])
@pytest.mark.parametrize("value", [0, -3])
def test_config_counts_below_one(field, value):
    _raises(lambda: Config(**{field: value}), field, str(value), ">= 1")


def test_config_count_not_integer():
    _raises(lambda: Config(n_robots=2.5), "n_robots", "2.5", "integer")
    _raises(lambda: Config(n_events=True), "n_events", "True", "integer")


@pytest.mark.parametrize("field", ["arena_size", "dt", "horizon_s", "robot_radius",
                                   "event_radius", "camera_fov", "contact_distance"])
@pytest.mark.parametrize("value", [-0.5, 0.0, math.nan, math.inf])
def test_config_lengths_positive_finite(field, value):
    _raises(lambda: Config(**{field: value}), field, repr(value), "> 0")


def test_config_too_many_colours_and_robots():
    _raises(lambda: Config(n_colours=4), "n_colours", "4", "1, 2 or 3")
    _raises(lambda: Config(n_robots=1000), "n_robots", "1000", "without overlap")


@pytest.mark.parametrize("field,value", [("backend", "webots"), ("camera", "raytrace"),
                                         ("choice", "random")])
def test_config_unknown_choice(field, value):
    text = _raises(lambda: Config(**{field: value}), field, repr(value), "one of")
    # the allowed values are listed
    allowed = {"backend": "planar", "camera": "interval", "choice": "ordered"}[field]
    assert allowed in text


def test_config_camera_row_and_offset():
    _raises(lambda: Config(camera_row=39), "camera_row", "39", "camera_height")
    _raises(lambda: Config(camera_offset=0.05), "camera_offset", "0.05", "robot_radius")
    _raises(lambda: Config(camera_fov=3.5), "camera_fov", "3.5", "pi")


def test_config_valid_is_hashable_and_frozen():
    a, b = Config(n_robots=2), Config(n_robots=2)
    assert a == b and hash(a) == hash(b)
    assert Config().n_steps == 2812
    with pytest.raises(Exception):
        a.n_robots = 3  # frozen


# --- Params -------------------------------------------------------------------------

@pytest.mark.parametrize("field,value,allowed", [
    ("theta", -1.0, ">= 0"),
    ("lost_threshold", -0.5, ">= 0"),
    ("perform_threshold", -2.0, ">= 0"),
    ("steepness", 0.0, "> 0"),
    ("steepness", -5.0, "> 0"),
    ("comm_range", -0.1, ">= 0"),
    ("saturation", 0.0, "> 0"),
    ("delta_theta", -0.01, ">= 0"),
    ("spec_down", -1.0, ">= 0"),
    ("alpha", -1.0, ">= 0"),
    ("beta", -2.0, ">= -1"),
    ("work_per_step", 1.5, "<= 1"),
    ("process_steps", 0.0, ">= 1"),
])
def test_params_out_of_range(field, value, allowed):
    _raises(lambda: Params(**{field: value}), field, repr(value), allowed)


@pytest.mark.parametrize("field", ["theta", "alpha", "comm_range", "delta_theta"])
@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf])
def test_params_non_finite(field, value):
    _raises(lambda: Params(**{field: value}), field, repr(value), "finite")


def test_params_steepness_inf_allowed_nan_not():
    assert math.isinf(float(Params(steepness=math.inf).steepness))
    _raises(lambda: Params(steepness=math.nan), "steepness", "nan", "> 0")


def test_params_bad_entry_in_a_batch_is_named():
    text = _raises(lambda: Params(theta=[5.0, -2.0, 8.0]), "theta", "-2.0", ">= 0")
    assert "5.0" not in text.split("allowed")[0]  # the bad value, not the first one


def test_params_unknown_field_and_non_number():
    _raises(lambda: Params(thetta=5), "thetta", "thetta", "allowed")
    _raises(lambda: Params(theta="high"), "theta", "'high'", "number")


def test_params_batch_broadcast_and_index():
    p = Params(theta=[5.0, 8.0], steepness=30)
    assert p.batch_size == 2 and len(p) == 2
    assert np.array_equal(p.steepness, np.float32([30, 30]))
    assert p[1] == Params(theta=8.0, steepness=30)
    assert Params.stack([p[0], p[1]]) == p
    with pytest.raises(AttributeError):
        p.theta = 3


def test_fractional_camera_row_is_refused():
    with pytest.raises(ValueError, match=r"camera_row=18\.5.*an integer"):
        Config(camera_row=18.5)


def test_params_with_different_batch_sizes_name_the_fields():
    with pytest.raises(ValueError, match=r"theta has 3, alpha has 2"):
        Params(theta=[5.0, 6.0, 7.0], alpha=[0.0, 1.0])
