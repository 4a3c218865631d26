import numpy as np
import pytest
from sklearn.metrics import average_precision_score, cohen_kappa_score, jaccard_score

from segmentation.metrics import paper_code_metrics, segmentation_metrics


def test_against_a_hand_computed_confusion_matrix():
    # 10 points: TP 2, FN 1, FP 2, TN 5
    target = np.array([1, 1, 1, 0, 0, 0, 0, 0, 0, 0])
    pred = np.array([1, 1, 0, 1, 1, 0, 0, 0, 0, 0])
    m = segmentation_metrics(target, pred)
    assert m["confusion"].tolist() == [[5, 2], [1, 2]]
    assert m["accuracy"] == pytest.approx(0.7)
    assert m["iou"][1] == pytest.approx(2 / 5)          # TP / (TP + FP + FN)
    assert m["iou"][0] == pytest.approx(5 / 8)          # TN / (TN + FN + FP)
    assert m["mean_iou"] == pytest.approx((2 / 5 + 5 / 8) / 2)
    p_o = 0.7
    p_e = (3 / 10) * (4 / 10) + (7 / 10) * (6 / 10)     # marginals of truth and prediction
    assert m["kappa"] == pytest.approx((p_o - p_e) / (1 - p_e))
    assert np.isnan(m["auc"])


def test_agrees_with_scikit_learn_on_random_data_and_honours_the_valid_mask():
    rng = np.random.default_rng(0)
    target = (rng.random((3, 20, 30)) < 0.1).astype(int)
    prob = np.clip(target * 0.5 + rng.random(target.shape) * 0.6, 0, 1)
    pred = (prob > 0.5).astype(int)
    valid = rng.random(target.shape) > 0.2
    pred_garbage = np.where(valid, pred, 1 - pred)      # what invalid points hold must not count
    m = segmentation_metrics(target, pred_garbage, prob, valid)
    t, p, s = target[valid], pred[valid], prob[valid]
    assert m["points"] == valid.sum()
    assert m["accuracy"] == pytest.approx((t == p).mean())
    assert m["kappa"] == pytest.approx(cohen_kappa_score(t, p))
    assert np.allclose(m["iou"], jaccard_score(t, p, average=None))
    assert m["auc"] == pytest.approx(average_precision_score(t, s))
    assert 0 < m["kappa"] < 1 and 0 < m["auc"] < 1


def test_all_background_prediction_has_zero_kappa():
    target = np.array([0] * 95 + [1] * 5)
    m = segmentation_metrics(target, np.zeros_like(target))
    assert m["accuracy"] == pytest.approx(0.95)
    assert m["kappa"] == pytest.approx(0.0)
    assert m["iou"][1] == 0.0


def test_bad_input_is_a_clear_error():
    with pytest.raises(ValueError, match="shape"):
        segmentation_metrics(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="class ids"):
        segmentation_metrics(np.array([0, 2]), np.array([0, 1]))
    with pytest.raises(ValueError, match="no valid points"):
        segmentation_metrics(np.zeros(3), np.zeros(3), valid=np.zeros(3, bool))


def test_paper_code_metrics_average_over_clouds_with_the_codes_kappa_and_strawberry_iou():
    # Cloud 0: 10 points with depth, TP 2, FN 1, FP 2, TN 5 (the cloud above); cloud 1: 4 points, TP 1,
    # FN 1, TN 2, and 2 points without depth whose scores must not count.
    target = np.array([[1, 1, 1, 0, 0, 0, 0, 0, 0, 0], [1, 1, 0, 0, 1, 0, 0, 0, 0, 0]])
    prob = np.array([[0.9, 0.6, 0.2, 0.7, 0.5, 0.1, 0.0, 0.3, 0.2, 0.1],
                     [0.95, 0.4, 0.1, 0.2, 0.99, 0.99, 0, 0, 0, 0]])
    valid = np.array([[True] * 10, [True] * 4 + [False] * 2 + [False] * 4])
    m = paper_code_metrics(target, prob, valid)
    # The code's kappa: p_e from the correct predictions, (P·TP + N·TN) / n²; not Cohen's.
    kappa0 = (0.7 - (3 * 2 + 7 * 5) / 100) / (1 - (3 * 2 + 7 * 5) / 100 + 5e-6)     # the code's 5e-6 too
    kappa1 = (0.75 - (2 * 1 + 2 * 2) / 16) / (1 - (2 * 1 + 2 * 2) / 16 + 5e-6)
    assert m["kappa"] == pytest.approx((kappa0 + kappa1) / 2)
    assert paper_code_metrics(target[:1], prob[:1], valid[:1])["kappa"] == pytest.approx(kappa0)
    cohen0 = segmentation_metrics(target[0], (prob[0] >= 0.5).astype(int))["kappa"]
    assert abs(kappa0 - cohen0) > 0.1                              # 0.49 against Cohen's 0.35
    assert m["accuracy"] == pytest.approx((0.7 + 0.75) / 2)
    assert m["iou"] == pytest.approx((2 / 5 + 1 / 2) / 2)          # strawberry alone, mean over clouds
    assert m["recall"] == pytest.approx((2 / 3 + 1 / 2) / 2)
    assert m["fpr"] == pytest.approx((2 / 7 + 0 / 2) / 2)
    assert m["clouds"] == 2 and 0 < m["auc"] < 1


def test_paper_code_auc_is_the_trapezoids_under_the_mean_curve_with_its_two_ends():
    # One cloud, one strawberry point scored 0.8 and one background point scored 0.6: precision 1/2 and
    # recall 1 up to 0.6, precision 1 from 0.65 to 0.8, nothing predicted above 0.8.
    target, prob, valid = np.array([[1, 0]]), np.array([[0.8, 0.6]]), np.ones((1, 2), bool)
    m = paper_code_metrics(target, prob, valid)
    # Points (recall, precision): (1, 0); (1, 0.5) at 0.5 to 0.6; (1, 1) at 0.65 to 0.8; (0, 0) at 0.85
    # and 0.9 (nothing predicted counts 0); (0, 1). Only the step from (1, 1) to (0, 0) has width.
    assert m["auc"] == pytest.approx(0.5)
    assert m["recall"] == 1.0 and m["fpr"] == 1.0 and m["iou"] == 0.5
    # Recall 1/2 from 0.5 on (precision 1/2 up to 0.6, then 1): the curve's first end adds the trapezoid
    # from (1, 0) to (0.5, 0.5), 0.125, to the 0.5 under precision 1.
    half = paper_code_metrics(np.array([[1, 1, 0, 0]]), np.array([[0.95, 0.3, 0.6, 0.1]]), np.ones((1, 4), bool))
    assert half["auc"] == pytest.approx(0.625)
    # A cloud with no strawberry and nothing predicted leaves IoU and recall undefined, not zero.
    empty = paper_code_metrics(np.zeros((1, 3), int), np.zeros((1, 3)), np.ones((1, 3), bool))
    assert np.isnan(empty["iou"]) and np.isnan(empty["recall"]) and empty["fpr"] == 0 and empty["kappa"] == 0
    with pytest.raises(ValueError, match="no valid points"):
        paper_code_metrics(target, prob, np.zeros((1, 2), bool))
    with pytest.raises(ValueError, match="cloud 0: .* differ in shape"):
        paper_code_metrics(target, prob[:, :1], valid)
    with pytest.raises(ValueError, match="one of each per cloud"):
        paper_code_metrics(target, prob, [])
    # Clouds of different sizes, as frames of different grids.
    two = paper_code_metrics([target[0], np.zeros(5, int)], [prob[0], np.zeros(5)], [valid[0], np.ones(5, bool)])
    assert two["clouds"] == 2 and two["recall"] == 1.0 and two["fpr"] == pytest.approx(0.5)
