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
    with pytest.raises(ValueError, match="a data row is malformed"):
        load_weather(garbled)
    not_epw = tmp_path / "notes.epw"
    not_epw.write_text("hello")
    with pytest.raises(ValueError, match="is not an EPW file"):
        load_weather(not_epw)


def test_wrong_length_arrays_are_rejected():
    with pytest.raises(ValueError, match=f"{HOURS_PER_YEAR} hourly values, got shape"):
        Weather("x", 0.0, 0.0, 0.0, np.zeros(10), np.zeros(10), np.zeros(10), np.zeros(10))
