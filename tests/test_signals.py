"""bdft.signals: Table 1 and Eq. 2, checked against exact answers."""

import numpy as np
import pytest
from bdft import signals

FS = 100.0
N = 8192  # 81.92 s at 100 Hz


def window_time():
    return np.arange(N) / FS


def test_base_frequency_is_two_pi_over_measurement_time():
    assert signals.base_frequency() == pytest.approx(2 * np.pi / 81.92, rel=1e-15)
    # Section III.A.1 prints omega_m = 0.0767 rad/s.
    assert round(signals.base_frequency(), 4) == 0.0767


def test_disturbance_frequencies_match_table_1():
    table = signals.disturbance_table()
    printed = [0.384, 0.844, 1.764, 2.838, 3.912, 5.446, 7.747, 10.508, 13.116, 17.334]
    # Table 1 prints three decimals; 13.1155 is printed as 13.116.
    np.testing.assert_allclose(table["omega"], printed, atol=6e-4)
    assert table["n"].tolist() == [5, 11, 23, 37, 51, 71, 101, 137, 171, 226]


def test_target_frequencies_match_table_1():
    np.testing.assert_allclose(signals.target_table("y")["omega"], [0.230, 0.537, 1.457], atol=5e-4)
    np.testing.assert_allclose(signals.target_table("z")["omega"], [0.153, 0.997, 1.304], atol=5e-4)


def test_k6_amplitude_defaults_to_the_corrected_value_and_the_printed_one_is_shipped():
    assert signals.disturbance_table()["amplitude_m"][5] == 7.568e-3
    printed = signals.thesis_forcing_path().with_name("table1_forcing_as_printed.tsv")
    assert signals.disturbance_table(printed)["amplitude_m"][5] == 7.568e-2
    # the two files differ in that one value only
    default, as_printed = signals.forcing_table(), signals.forcing_table(printed)
    assert (default["amplitude"] != as_printed["amplitude"]).sum() == 1


def test_corrected_k6_amplitude_continues_the_low_pass_shape():
    amplitude = signals.disturbance_table()["amplitude_m"].to_numpy()
    assert np.all(np.diff(amplitude) < 0), "position amplitudes must fall monotonically"


def test_every_line_lies_on_its_own_bin_with_the_table_amplitude():
    t = window_time()
    table = signals.disturbance_table()
    spectrum = np.fft.rfft(signals.disturbance_acceleration(t, table)) * 2 / N
    excited = np.abs(spectrum) > 1e-9
    assert np.flatnonzero(excited).tolist() == table["n"].tolist()
    np.testing.assert_allclose(np.abs(spectrum[table["n"]]), table["accel_amplitude"], rtol=1e-9)
    for axis in ("y", "z"):
        tt = signals.target_table(axis)
        spec_t = np.fft.rfft(signals.target_signal(t, axis)) * 2 / N
        assert np.flatnonzero(np.abs(spec_t) > 1e-9).tolist() == tt["n"].tolist()
        np.testing.assert_allclose(np.abs(spec_t[tt["n"]]), tt["amplitude_mm"], rtol=1e-9)


def test_acceleration_is_the_second_derivative_of_position():
    # Central second difference at 10 kHz: truncation error h^2 w^4 A / 12 < 1e-7 m/s^2.
    h = 1e-4
    t = np.linspace(8.08, 90.0, 2001)
    pos = signals.disturbance_position
    numeric = (pos(t + h) - 2 * pos(t) + pos(t - h)) / h**2
    np.testing.assert_allclose(signals.disturbance_acceleration(t), numeric, atol=2e-5)


def test_targets_are_mirrored_between_consecutive_runs():
    t = window_time()
    y0, y1 = signals.target_signal(t, "y", 0), signals.target_signal(t, "y", 1)
    z0, z2 = signals.target_signal(t, "z", 0), signals.target_signal(t, "z", 2)
    np.testing.assert_allclose(y1, -y0)
    np.testing.assert_allclose(z2, -z0)
    realisations = {tuple(np.sign(s)) for s in signals.MIRROR_SIGNS}
    assert len(realisations) == 4


def test_disturbance_and_target_bins_are_disjoint_and_on_the_grid():
    bins = signals.frequency_grid()
    assert not set(bins["disturbance"]) & (set(bins["target_y"]) | set(bins["target_z"]))


def test_check_frequency_grid_rejects_off_grid_and_shared_bins():
    omega_m = signals.base_frequency()
    with pytest.raises(ValueError, match="not integer multiples"):
        signals.check_frequency_grid({"a": [5.5 * omega_m]})
    with pytest.raises(ValueError, match="share DFT bins"):
        signals.check_frequency_grid({"a": [5 * omega_m], "b": [5 * omega_m, 7 * omega_m]})


def test_the_default_design_is_table_1_read_from_its_file_bit_for_bit():
    table = signals.forcing_table()
    assert table["signal"].value_counts().to_dict() == {"disturbance": 10, "target_y": 3,
                                                        "target_z": 3}
    # the decimal of Table 1 parses to the same double as the literal
    assert table["amplitude"].iloc[0] == 1.067e-1 and table["phase"].iloc[0] == -0.269
    assert signals.target_table("z")["amplitude_mm"].tolist() == [22.771, 39.775, 47.511]
    assert signals.forcing_records()[10] == {"signal": "target_y", "n": 3, "amplitude": 32.767,
                                             "phase": 1.445}


def _write(tmp_path, text):
    path = tmp_path / "forcing.tsv"
    path.write_text(text)
    return path


def test_a_lab_design_with_its_own_window_and_a_per_axis_disturbance(tmp_path):
    path = _write(tmp_path, "signal\tn\tamplitude\tphase\tnote\n"
                            "disturbance\t3\t0.1\t0\t\ndisturbance\t7\t0.05\t1\tx\n"
                            "disturbance_z\t5\t0.08\t0.5\t\n"
                            "target_y\t2\t30\t0\t\ntarget_z\t4\t20\t0\t\n")
    table = signals.disturbance_table(path, 40.96, axis="y")
    assert table["n"].tolist() == [3, 7]
    np.testing.assert_allclose(table["omega"], [3 * 2 * np.pi / 40.96, 7 * 2 * np.pi / 40.96],
                               rtol=1e-15)
    assert signals.disturbance_bins(path, "z").tolist() == [5]  # its own axis' lines
    assert signals.excited_bins(path, "y").tolist() == [2, 3, 4, 7]
    conditions = {"HOR": {"motion_axis": "y", "input": "touch_y"},
                  "VER": {"motion_axis": "z", "input": "touch_z"}}
    assert {k: v.tolist() for k, v in signals.condition_bins(path, conditions, "target").items()} \
        == {"HOR": [2], "VER": [4]}
    lo, hi = signals.condition_bands(path, conditions, 40.96)["HOR"]
    assert (lo, hi) == pytest.approx((3 * 2 * np.pi / 40.96, 7 * 2 * np.pi / 40.96), rel=1e-15)


@pytest.mark.parametrize("text, problem", [
    ("signal\tn\tamplitude\n", "missing column(s) phase"),
    ("signal\tn\tamplitude\tphase\nwind\t3\t1\t0\n", "unknown signal(s) ['wind']"),
    ("signal\tn\tamplitude\tphase\ndisturbance\t2.5\t1\t0\n", "n must be a whole number"),
    ("signal\tn\tamplitude\tphase\ndisturbance\t3\t-1\t0\n", "amplitude must be finite and > 0"),
    ("signal\tn\tamplitude\tphase\ndisturbance\t3\t1\t0\ndisturbance\t3\t1\t0\n",
     "disturbance lists n = 3 twice"),
    ("signal\tn\tamplitude\tphase\ntarget_y\t3\t1\t0\n", "no disturbance line"),
    ("signal\tn\tamplitude\tphase\ndisturbance\t3\t1\t0\ntarget_z\t3\t1\t0\n",
     "share bin(s) n = [3]"),
])
def test_a_bad_forcing_file_is_refused_naming_the_file_and_the_problem(tmp_path, text, problem):
    path = _write(tmp_path, text)
    with pytest.raises(ValueError) as err:
        signals.read_forcing(path)
    assert str(path) in str(err.value) and problem in str(err.value)
