import csv

import cv2
import numpy as np
import pytest

from sensors.cli import main
from segmentation.paper_table import MODELS, PAPER, TableConfig, format_table, paper_table, write_report

TINY = TableConfig(seed=0, start=1.0, step=0.3, stops=4, size=(64, 48), width=0.0625, epochs=1,
                   batch_size=3, points=256, overlays=1, device="cpu")
SOURCES = ["truth", "emulated://d435?depth=424x240"]


@pytest.fixture(scope="module")
def entries(tmp_path_factory):
    return paper_table(TINY, SOURCES, checkpoints=tmp_path_factory.mktemp("ckpt"), progress=False)


def test_every_source_gets_every_model_measured_on_its_held_out_stops(entries):
    assert [(e.source, e.model) for e in entries] == [(s, m) for s in SOURCES for m in MODELS]
    for e in entries:
        m = e.metrics
        assert (e.train_frames, e.test_frames) == (3, 1)            # 80/20 of 4 stops
        assert 0 <= m["accuracy"] <= 1 and -1 <= m["kappa"] <= 1
        assert 0 <= m["mean_iou"] <= 1 and 0 <= m["auc"] <= 1
        assert e.target.shape == e.probability.shape == (1, 48, 64)
        assert m["points"] == int(e.valid.sum()) > 0
        assert m["confusion"].sum() == m["points"]
        assert ((e.probability >= 0) & (e.probability <= 1)).all()
        assert (e.probability[~e.valid] == 0).all()
        assert e.target[e.valid].any(), "the held-out stop of this row has strawberries"


def test_rows_are_paired_with_the_papers_figures_by_sensor_kind(entries):
    truth, stereo = entries[0], entries[3]
    assert truth.paper_row == "scans" and truth.paper is None       # the paper has no truth row
    assert stereo.device_model.lower().startswith("d435") and stereo.paper_row == "stereo"
    assert stereo.paper == PAPER[("stereo", "CNN3D")]
    # The truth source measures the noise-free depth: no depth where the truth has none, and vice versa.
    assert not np.array_equal(truth.valid, stereo.valid)


def test_report_writes_markdown_csv_pr_curves_and_overlays(entries, tmp_path):
    paths = write_report(entries, tmp_path, TINY, command="berrysense evaluate --paper-table")
    md = (tmp_path / "table.md").read_text()
    ours, as_code = md.split("## As the paper's evaluation code counts")
    assert ours.count("\n| truth |") == as_code.count("\n| truth |") == 3      # one row per model in each
    assert ours.count("| 92.11 | 0.62 | 0.42 | 0.62 |") == as_code.count("| 92.11 | 0.62 | 0.42 | 0.62 |") == 1
    rows = list(csv.DictReader((tmp_path / "table.csv").open()))
    assert len(rows) == 6 and {r["model"] for r in rows} == set(MODELS)
    for r, e in zip(rows, entries):
        assert 0 <= float(r["accuracy"]) <= 100 and 0 <= float(r["auc"]) <= 1
        # False negatives and positives: the off-diagonal of the held-out confusion matrix.
        target, predicted = e.target[e.valid] == 1, e.probability[e.valid] > TINY.threshold
        assert int(r["false_negatives"]) == int((target & ~predicted).sum())
        assert int(r["false_positives"]) == int((~target & predicted).sum())
        assert int(r["valid_points"]) == int(e.valid.sum())
        assert float(r["fp_percent"]) == pytest.approx(100 * int(r["false_positives"]) / int(r["valid_points"]), abs=1e-3)
        # Strawberry pixels without depth: none on the noise-free truth, some on the stereo camera's
        # held-out stop; counted as missed, they join the false negatives.
        assert (int(r["holes"]) == 0) == (e.source == "truth")
        assert float(r["fn_holes_percent"]) == pytest.approx(
            100 * (int(r["false_negatives"]) + int(r["holes"])) / int(r["valid_points"]), abs=1e-3)
    assert len({r["holes"] for r in rows if r["source"] != "truth"}) == 1     # one count per source
    # As the paper's code counts: with one held-out cloud its means are that cloud's own figures.
    for r, e in zip(rows, entries):
        fn, fp, valid = int(r["false_negatives"]), int(r["false_positives"]), int(r["valid_points"])
        positives = int((e.target[e.valid] == 1).sum())
        assert float(r["paper_code_iou"]) == pytest.approx(float(r["strawberry_iou"]), abs=1e-4)
        assert float(r["paper_code_missed_percent"]) == pytest.approx(100 * fn / positives, abs=1e-3)
        assert float(r["paper_code_marked_percent"]) == pytest.approx(100 * fp / (valid - positives), abs=1e-3)
        tp, tn = positives - fn, valid - positives - fp          # the code's kappa from the same counts
        expected = (positives * tp + (valid - positives) * tn) / valid ** 2
        kappa = ((tp + tn) / valid - expected) / (1 - expected)
        assert float(r["paper_code_kappa"]) == pytest.approx(kappa, abs=1e-3)
        assert float(r["strawberry_weight"]) > 1               # from the fraction: strawberries are the rare class
        assert float(r["paper_code_accuracy"]) == pytest.approx(float(r["accuracy"]), abs=1e-3)
    assert "| missed [%] | marked [%] |" in as_code
    assert "CNN3D, as the paper's code counts: the most strawberry points missed on " in md
    assert "| FN [%] | FP [%] | FN + holes [%] |" in md and "CNN3D errs mostly by: truth " in md
    stereo = next(e for e in entries if e.model == "CNN3D" and e.source != "truth")
    fn, fp = int(rows[3]["false_negatives"]), int(rows[3]["false_positives"])
    assert f"FP {fp}, FN {fn + stereo.holes} points" in md.split("counted as missed: ")[1]
    assert cv2.imread(str(tmp_path / "pr_curves.png")) is not None
    overlays = sorted((tmp_path / "overlays").glob("*.png"))
    assert len(overlays) == 6 and cv2.imread(str(overlays[0])).shape == (96, 256, 3)   # colour | overlay, 2x
    assert tmp_path / "table.md" in paths and format_table(entries) in md


def test_cli_rejects_a_table_without_held_out_stops(capsys):
    assert main(["evaluate", "--paper-table", "--stops", "1"]) == 2
    assert "at least 2 stops" in capsys.readouterr().err
