"""Design specs: what is refused (naming the key), how a point of the space becomes a layout,
and the aperture cost against the piston's textbook beam width."""

from __future__ import annotations

import math

import pytest

from fewbeam._config import ConfigError
from fewbeam.design.spec import aperture_cm2, layout_key, load_design
from fewbeam.sonar import load_sonar
from fewbeam.world import Environment

BASE = {"name": "t", "space": {"beams": [1, 5]}}


def spec(**changes):
    data = {**BASE, **changes}
    return load_design(data)


@pytest.mark.parametrize("changes, words", [
    ({"space": {}}, ["[space]", "empty space"]),
    ({"space": None}, ["[space]", "empty space"]),
    ({"space": {"beams": 3, "azimuth_deg": 15.0, "horizontal_width_deg": 10.0,
                "vertical_width_deg": 10.0}}, ["every parameter is fixed"]),
    ({"space": {"beams": [4, 2]}}, ["space.beams", "inverted bounds"]),
    ({"space": {"azimuth_deg": [30.0, 10.0]}}, ["space.azimuth_deg", "inverted bounds"]),
    ({"space": {"horizontal_width_deg": [20, 5]}}, ["space.horizontal_width_deg", "inverted"]),
    ({"space": {"colour": "red"}}, ["unknown parameter 'colour'"]),
    ({"space": {"family": []}}, ["space.family", "empty choice"]),
    ({"space": {"family": ["horn"]}}, ["space.family", "'horn'"]),
    ({"space": {"beams": [1, 9]}}, ["space.beams", "at most"]),
    ({"space": {"azimuth_deg": [0.0, 20.0]}}, ["space.azimuth_deg", "outside"]),
    ({"space": {"width_step_deg": 0}}, ["space.width_step_deg", "> 0"]),
    ({"colour": 1}, ["unknown key 'colour'"]),
    ({"maps": 0}, ["maps = 0"]),
    ({"population": 1}, ["population = 1"]),
    ({"cost": "price"}, ["cost = 'price'"]),
    ({"reference": "five"}, ["reference = 'five'"]),
    ({"compare": ["single", "single"]}, ["compare", "distinct"]),
    ({"compare": ["nope"]}, ["compare", "'nope'"]),
    ({"base_sonar": "nope"}, ["base_sonar"]),
    ({"vary": {"world.n_obstacles": [1, 2]}}, ["[vary]"]),
    ({"world": {"n_obstacles": -1}}, ["world.n_obstacles"]),
    ({"world": {"colour": 1}}, ["world", "'colour'"]),
])
def test_bad_specs_are_refused_naming_the_key(changes, words):
    with pytest.raises(ConfigError) as err:
        spec(**changes)
    for word in words:
        assert word in str(err.value)


def test_a_spec_file_that_is_missing_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_design(tmp_path / "none.toml")


def test_every_candidate_has_the_same_parameters_those_of_the_largest_count():
    s = spec()
    names = list(s.space.parameters())
    assert names[0] == "beams"
    assert {f"pair{k}_azimuth_deg" for k in (1, 2)} <= set(names)
    assert "pair3_azimuth_deg" not in names                    # 5 beams: two pairs at most
    assert "centre_horizontal_width_deg" in names
    even = spec(space={"beams": [2, 2]})
    assert not any(n.startswith("centre") for n in even.space.parameters())


def test_a_point_becomes_a_symmetric_layout_and_pair_order_does_not_matter():
    s = spec()
    point = {"beams": 5, "centre_horizontal_width_deg": 10.0, "centre_vertical_width_deg": 12.0,
             "pair1_azimuth_deg": 30.0, "pair1_horizontal_width_deg": 20.0,
             "pair1_vertical_width_deg": 10.0, "pair2_azimuth_deg": 15.0,
             "pair2_horizontal_width_deg": 8.0, "pair2_vertical_width_deg": 9.0}
    sonar = load_sonar(s.layout(point))
    az = [round(math.degrees(b.azimuth_rad), 6) for b in sonar.beams]
    assert az == [30.0, 15.0, 0.0, -15.0, -30.0]                # port to starboard, mirrored
    widths = [round(math.degrees(b.horizontal_width_rad), 6) for b in sonar.beams]
    assert widths == [20.0, 8.0, 10.0, 8.0, 20.0]               # each pair keeps its widths
    swapped = {**point}
    for name in ("azimuth_deg", "horizontal_width_deg", "vertical_width_deg"):
        swapped[f"pair1_{name}"], swapped[f"pair2_{name}"] = (point[f"pair2_{name}"],
                                                              point[f"pair1_{name}"])
    assert layout_key(load_sonar(s.layout(swapped))) == layout_key(sonar)
    three = load_sonar(s.layout({**point, "beams": 3}))         # outer pair ignored
    assert [round(math.degrees(b.azimuth_rad), 6) for b in three.beams] == [30.0, 0.0, -30.0]
    two = load_sonar(s.layout({**point, "beams": 2}))            # no centre beam
    assert [round(math.degrees(b.azimuth_rad), 6) for b in two.beams] == [30.0, -30.0]
    other = load_sonar(s.layout({**point, "pair1_vertical_width_deg": 11.0}))
    assert layout_key(other) != layout_key(sonar)


def test_shared_settings_come_from_the_base_sonar():
    s = spec(base_sonar="three-fan", space={"beams": [1, 3], "frequency_khz": [100, 300]})
    sonar = load_sonar(s.layout({"beams": 1, "frequency_khz": 150.0}))
    base = load_sonar("three-fan")
    assert sonar.frequency_hz == 150e3
    assert sonar.source_level_db == base.source_level_db
    assert sonar.pulse_length_s == base.pulse_length_s


# A circular piston's one-way pattern 2·J1(x)/x falls by 3 dB at x = ka·sin(θ/2) = 1.616
# (Kinsler et al., *Fundamentals of Acoustics*, 4th ed., §7.5; Urick 1983, §3.5: θ₃dB =
# 2·asin(0.514 λ/D)).  A 6 dB two-way width is that 3 dB one-way width, so its face area is
# π (1.616 / (k sin(θ/2)))², with c = 1490.3 m/s (Medwin, 10 °C, 35 ppt, 50 m).
@pytest.mark.parametrize("width_deg, frequency_hz", [(10.0, 200e3), (20.0, 200e3),
                                                     (10.0, 400e3)])
def test_aperture_of_a_circular_piston_matches_its_textbook_beam_width(width_deg, frequency_hz):
    from fewbeam.design.spec import shared_settings

    sonar = load_sonar({**shared_settings(load_sonar("three")), "name": "p",
                        "frequency_hz": frequency_hz, "beams": [
        {"horizontal_width_deg": width_deg, "vertical_width_deg": width_deg,
         "width_level_db": 6.0206, "family": "piston"}]})
    env = Environment()
    from fewbeam.acoustics.seawater import sound_speed

    c = float(sound_speed(env.temperature_c, env.salinity_ppt, env.depth_m))
    assert abs(c - 1490.3) < 0.5
    k = 2.0 * math.pi * frequency_hz / c
    radius_m = 1.616 / (k * math.sin(math.radians(width_deg) / 2.0))
    expected = 1e4 * math.pi * radius_m ** 2
    assert aperture_cm2(sonar, env) == pytest.approx(expected, rel=2e-3)


def test_the_cost_is_the_beam_count_or_the_face_area():
    point = {"beams": 3, "centre_horizontal_width_deg": 10.0, "centre_vertical_width_deg": 10.0,
             "pair1_azimuth_deg": 15.0, "pair1_horizontal_width_deg": 10.0,
             "pair1_vertical_width_deg": 10.0}
    s = spec()
    assert s.cost_of(load_sonar(s.layout(point))) == 3.0
    a = spec(cost="aperture")
    narrow = a.cost_of(load_sonar(a.layout(point)))
    wide = a.cost_of(load_sonar(a.layout({**point, "pair1_horizontal_width_deg": 20.0})))
    assert wide < narrow                        # a wider beam needs a smaller face
