"""The protocol command of 2.5.1: a repeated split with the dissertation's numbers beside ours."""

from ua_sumo.detect.protocol import main


def test_protocol_report_on_a_small_set(tmp_path, drives, steps_per_point):
    ep = tmp_path / "scripted" / "episodes"
    ep.mkdir(parents=True)
    for i, tr in enumerate(drives):
        tr.frame.to_parquet(ep / f"ep{i:04d}.parquet")
        tr.oversampled.to_parquet(ep / f"ep{i:04d}.oversampled.parquet")
    out = tmp_path / "report.md"
    args = [str(tmp_path / "scripted"), "--out", str(out), "--repeats", "2",
            "--train-trials", "4", "--epochs", "40", "--rows-per-point", str(steps_per_point),
            "--no-extras"]  # fmt: skip
    assert main(args) == 0
    text = out.read_text()
    assert "5 trials of 600 points at tau = 0.1 s; 2 repeats" in text
    assert "| Unintended acceleration |" in text and "93.00% +- 2.34%" in text
    assert "TP = 63, FP = 3, FN = 4, TN = 8840" in text
    # One row per repeat in the events table.
    assert "\n| 0 | " in text and "\n| 1 | " in text and "\n| 2 | " not in text
