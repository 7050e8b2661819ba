"""EPW reading, interpolation to the minute, facade irradiance, bad files."""

import numpy as np
import pytest

from torchrl_hvac.envs.weather import HOURS_PER_YEAR, Weather, load_weather, weather_names


@pytest.fixture(scope="module")
def fresno():
    return load_weather("usa_ca_fresno")


def test_reads_the_fresno_tmy3_file(fresno):
    assert fresno.latitude_deg == pytest.approx(36.78)
    assert fresno.timezone_h == -8.0
    august = fresno.outdoor_temperature_c[212 * 24 : 243 * 24]
    assert 30.0 < august.max() < 45.0 and 10.0 < august.min() < 25.0


def test_minute_interpolation_hits_the_hourly_values(fresno):
    minutely = fresno.minutely_outdoor_temperature()
    # Row i is the temperature at the end of hour i, i.e. minute 60 * (i + 1).
    assert np.allclose(minutely[60 : 60 * 100 : 60], fresno.outdoor_temperature_c[:99])
    halfway = minutely[90]
    assert halfway == pytest.approx(np.mean(fresno.outdoor_temperature_c[:2]))


def test_facades_see_the_sun_where_they_face(fresno):
    day = 212 * 24  # August 1
    south = fresno.hourly_facade_irradiance(180.0)[day : day + 24]
    north = fresno.hourly_facade_irradiance(0.0)[day : day + 24]
    east = fresno.hourly_facade_irradiance(90.0)[day : day + 24]
    west = fresno.hourly_facade_irradiance(270.0)[day : day + 24]
    assert east[8] > west[8] and west[16] > east[16]  # morning east, afternoon west
    assert south[12] > north[12]
    assert (south[:4] == 0).all()  # night


def test_unknown_weather_name_lists_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown weather 'mars'.*usa_ca_fresno"):
        load_weather("mars")
    assert "usa_ca_fresno" in weather_names()


def test_truncated_epw_file_is_a_clear_error(tmp_path, fresno):
    from pyenergyplus.dataset import weather_files

    lines = open(weather_files["usa_ca_fresno"], encoding="latin-1").read().splitlines()
    short = tmp_path / "short.epw"
    short.write_text("\n".join(lines[:1000]))
    with pytest.raises(ValueError, match=r"short.epw' has 992 hourly rows, expected 8760"):
        load_weather(short)
    garbled = tmp_path / "garbled.epw"
    garbled.write_text("\n".join(lines[:8] + [line.replace(",", ";") for line in lines[8:]]))
    with pytest.raises(ValueError, match=r"line 9: dry bulb temperature \(field 7\) should be"):
        load_weather(garbled)
    not_epw = tmp_path / "notes.epw"
    not_epw.write_text("hello")
    with pytest.raises(ValueError, match="is not an EPW file"):
        load_weather(not_epw)


def _fresno_with(tmp_path, edit):
    """A copy of the Fresno EPW with ``edit(fields, hour)`` applied to every data row."""
    from pyenergyplus.dataset import weather_files

    lines = open(weather_files["usa_ca_fresno"], encoding="latin-1").read().splitlines()
    rows = [line.split(",") for line in lines[8:]]
    for hour, fields in enumerate(rows):
        edit(fields, hour)
    path = tmp_path / "edited.epw"
    path.write_text("\n".join(lines[:8] + [",".join(fields) for fields in rows]))
    return path


def test_epw_missing_markers_are_interpolated_with_a_count(tmp_path, fresno):
    gap = range(5000, 5003)  # three hours of missing dry bulb, one of missing DNI

    def mark(fields, hour):
        if hour in gap:
            fields[6] = "99.9"
        if hour == 100:
            fields[14] = "9999"

    with pytest.warns(
        UserWarning,
        match=r"3 dry bulb temperature \(first on line 5009\).*"
        r"1 direct normal radiation \(first on line 109\)",
    ):
        weather = load_weather(_fresno_with(tmp_path, mark))
    before, after = fresno.outdoor_temperature_c[4999], fresno.outdoor_temperature_c[5003]
    assert np.allclose(weather.outdoor_temperature_c[list(gap)], np.linspace(before, after, 5)[1:4])
    assert weather.outdoor_temperature_c.max() < 50.0  # no 99.9 °C air reaches the env
    assert weather.dni_w_per_m2[100] == pytest.approx(
        (fresno.dni_w_per_m2[99] + fresno.dni_w_per_m2[101]) / 2
    )


def test_epw_values_out_of_range_or_all_missing_are_refused_with_the_line(tmp_path):
    def hot(fields, hour):
        if hour == 7:
            fields[6] = "85.0"

    with pytest.raises(ValueError, match=r"line 16: dry bulb temperature 85.0 is outside"):
        load_weather(_fresno_with(tmp_path, hot))

    def blank(fields, hour):
        fields[13] = "9999"

    with pytest.raises(
        ValueError, match="every global horizontal radiation value is EPW's missing"
    ):
        load_weather(_fresno_with(tmp_path, blank))


def test_wrong_length_arrays_are_rejected():
    with pytest.raises(ValueError, match=f"{HOURS_PER_YEAR} hourly values, got shape"):
        Weather("x", 0.0, 0.0, 0.0, np.zeros(10), np.zeros(10), np.zeros(10), np.zeros(10))
