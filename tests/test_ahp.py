"""AHP weights: matrices in missions/ahp.toml, eigenvector weights, CR checks, categories, CLI."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import load_tool

from agents.env import ahp, ahp_report
from agents.env.ahp import AHPError, CategoryThresholds, categorize, load_ahp, read_ahp_file

REPO = Path(__file__).resolve().parents[1]
SHIPPED = REPO / "missions" / "ahp.toml"

TABLE1 = {
    "l1": [0.417, 0.417, 0.083, 0.083],
    "l2": [0.083, 0.083, 0.417, 0.417],
    "l3": [0.136, 0.191, 0.042, 0.631],
    "l4": [0.103, 0.137, 0.724, 0.035],
}

CONSISTENT_UPPER = "[[1, 5, 5], [5, 5], [1]]"
INCONSISTENT_UPPER = '[[1, "1/9", 4], ["1/9", 8], [9]]'


def ahp_text(**tables: str | None) -> str:
    """An AHP file: every matrix table consistent unless replaced (None drops the table)."""
    bodies = {
        "categories": "obstacle_near_m = 20.0\nsurvivor_near_m = 20.0",
        **{name: f"upper = {CONSISTENT_UPPER}" for name in ahp.MATRIX_TABLES},
    }
    bodies.update(tables)
    parts = [
        'criteria = ["time_efficiency", "energy_efficiency", "obstacle_avoidance", '
        '"human_preference"]'
    ]
    parts += [f"[{name}]\n{body}" for name, body in bodies.items() if body is not None]
    return "\n\n".join(parts) + "\n"


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "ahp.toml"
    path.write_text(text)
    return path


def expect_error(path: Path, *fragments: str) -> str:
    with pytest.raises(AHPError) as info:
        read_ahp_file(path)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment in message, message
    return message


# --- the shipped matrices against the paper ---------------------------------------------


def test_table1_constant_matches_the_paper() -> None:
    assert {k: list(v) for k, v in ahp.PAPER_TABLE1.items()} == TABLE1


@pytest.mark.parametrize("category", ["l1", "l2", "l3", "l4"])
def test_shipped_weights_reproduce_table1(category: str) -> None:
    weights = load_ahp(SHIPPED).table[ahp.CATEGORIES.index(category)]
    assert np.abs(weights - TABLE1[category]).max() <= 0.005
    assert math.isclose(weights.sum(), 1.0, abs_tol=1e-12)


def test_shipped_l1_to_l3_consistent_and_round_to_table1() -> None:
    weights = load_ahp(SHIPPED)
    for k in range(3):
        assert weights.cr[k] < 0.1
        assert not weights.override_used[k]
        assert np.round(weights.table[k], 3).tolist() == TABLE1[ahp.CATEGORIES[k]]


def test_shipped_l4_table1_needs_its_documented_override() -> None:
    m = read_ahp_file(SHIPPED).matrices["l4"]
    assert 0.1 <= m.cr < m.cr_limit
    assert m.cr == pytest.approx(0.1661, abs=5e-4)
    assert m.override_used and m.cr_override_reason
    weights = load_ahp(SHIPPED)
    assert weights.l4_variant == "table1" and weights.override_used[3]
    np.testing.assert_array_equal(weights.table[3], m.weights)


def test_shipped_l4_consistent_variant() -> None:
    weights = load_ahp(SHIPPED, l4_variant="consistent")
    assert weights.l4_variant == "consistent"
    assert weights.cr[3] < 0.1 and not any(weights.override_used)
    distance = np.abs(weights.table[3] - TABLE1["l4"]).max()
    assert 0.005 < distance == pytest.approx(0.0091, abs=2e-4)
    np.testing.assert_array_equal(weights.table[:3], load_ahp(SHIPPED).table[:3])


def test_default_path_is_the_missions_folder(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("UAV_SAR_MISSIONS", raising=False)
    assert ahp.missions_dir() == REPO / "missions"
    assert load_ahp().source == SHIPPED


def test_missions_env_var_wins(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    write(tmp_path, ahp_text())
    monkeypatch.setenv("UAV_SAR_MISSIONS", str(tmp_path))
    assert ahp.missions_dir() == tmp_path
    assert load_ahp().source == tmp_path / "ahp.toml"


def test_unknown_l4_variant() -> None:
    with pytest.raises(AHPError, match="l4_variant"):
        load_ahp(SHIPPED, l4_variant="paper")


def test_weight_table_is_read_only_and_indexed_by_label() -> None:
    weights = load_ahp(SHIPPED)
    assert weights.table.shape == (4, 4)
    with pytest.raises(ValueError):
        weights.table[0, 0] = 1.0
    labels = np.array([0, 3, 2])
    np.testing.assert_array_equal(weights.weights(labels), weights.table[[0, 3, 2]])
    assert weights.categorize(5.0, 50.0) == 3


def test_search_tool_agrees_with_the_module() -> None:
    tool = load_tool("ahp_search")
    matrices = read_ahp_file(SHIPPED).matrices
    stack = np.array([m.matrix for m in matrices.values()])
    weights, lam = tool.perron(stack)
    for k, m in enumerate(matrices.values()):
        np.testing.assert_allclose(weights[k], m.weights, atol=1e-10)
        assert lam[k] == pytest.approx(m.lambda_max, abs=1e-9)


# --- eigenvector and consistency on hand-checked matrices -------------------------------


def test_consistent_matrix_gives_its_generating_vector() -> None:
    v = np.array([8.0, 4.0, 2.0, 1.0])
    weights, lambda_max = ahp.perron_weights(np.outer(v, 1.0 / v))
    np.testing.assert_allclose(weights, v / v.sum(), atol=1e-12)
    assert lambda_max == pytest.approx(4.0, abs=1e-12)
    ci, cr = ahp.consistency(lambda_max, 4)
    assert ci == pytest.approx(0.0, abs=1e-12) and cr == pytest.approx(0.0, abs=1e-12)


def test_three_by_three_closed_form() -> None:
    # For a12 = a, a13 = b, a23 = c: lambda_max = 1 + t + 1/t with t = (a c / b)^(1/3), and
    # the weights are the row geometric means. a = 3, b = 5, c = 3: t = 1.8^(1/3) = 1.21644,
    # lambda_max = 3.03851, CI = 0.019256, CR = CI / 0.58 = 0.03320.
    a, b, c = 3.0, 5.0, 3.0
    matrix = np.array([[1, a, b], [1 / a, 1, c], [1 / b, 1 / c, 1]])
    weights, lambda_max = ahp.perron_weights(matrix)
    t = (a * c / b) ** (1 / 3)
    assert lambda_max == pytest.approx(1 + t + 1 / t, abs=1e-12)
    geometric = np.prod(matrix, axis=1) ** (1 / 3)
    np.testing.assert_allclose(weights, geometric / geometric.sum(), atol=1e-12)
    ci, cr = ahp.consistency(lambda_max, 3)
    assert ci == pytest.approx(0.019256, abs=1e-6)
    assert cr == pytest.approx(0.03320, abs=1e-5)


def test_random_index_table() -> None:
    assert ahp.RANDOM_INDEX[4] == 0.90
    assert sorted(ahp.RANDOM_INDEX) == list(range(1, 11))
    assert ahp.consistency(2.0, 2) == (0.0, 0.0)
    with pytest.raises(ValueError):
        ahp.consistency(11.0, 11)


def test_full_matrix_form_equals_upper_form(tmp_path: Path) -> None:
    full = '[[1, 2, 4, 8], ["1/2", 1, 2, 4], [0.25, 0.5, 1, 2], ["1/8", 0.25, 0.5, 1]]'
    path = write(tmp_path, ahp_text(l3=f"matrix = {full}"))
    m = read_ahp_file(path).matrices["l3"]
    np.testing.assert_allclose(m.weights, np.array([8, 4, 2, 1]) / 15, atol=1e-12)
    assert m.upper_text() == ["2", "4", "8", "2", "4", "2"]


def test_near_scale_decimals_are_read_as_scale_values(tmp_path: Path) -> None:
    upper_l3 = "upper = [[0.5, 5, 0.2], [5, 0.2], [0.111]]"
    upper_l2 = "upper = [[0.333, 1, 0.333], [3, 1], [0.333]]"
    matrices = read_ahp_file(write(tmp_path, ahp_text(l2=upper_l2, l3=upper_l3))).matrices
    assert matrices["l3"].upper_text() == ["1/2", "5", "1/5", "5", "1/5", "1/9"]
    np.testing.assert_allclose(matrices["l3"].weights, load_ahp(SHIPPED).table[2], atol=1e-12)
    np.testing.assert_allclose(matrices["l2"].weights, [1 / 8, 3 / 8, 1 / 8, 3 / 8], atol=1e-12)


# --- CR limit and override --------------------------------------------------------------


def test_inconsistent_matrix_refused_without_override(tmp_path: Path) -> None:
    path = write(tmp_path, ahp_text(l4=f"upper = {INCONSISTENT_UPPER}"))
    message = expect_error(path, "[l4]", "CR = 0.166", "cr_limit", "cr_override_reason")
    assert "cr_limit = 0.17" in message


def test_inconsistent_matrix_accepted_with_override(tmp_path: Path) -> None:
    body = f'upper = {INCONSISTENT_UPPER}\ncr_limit = 0.2\ncr_override_reason = "paper value"'
    m = read_ahp_file(write(tmp_path, ahp_text(l4=body))).matrices["l4"]
    assert m.override_used and m.cr_limit == 0.2 and m.cr_override_reason == "paper value"


def test_override_limit_below_cr_still_refuses(tmp_path: Path) -> None:
    body = f'upper = {INCONSISTENT_UPPER}\ncr_limit = 0.15\ncr_override_reason = "x"'
    expect_error(write(tmp_path, ahp_text(l4=body)), "[l4]", "not below the limit 0.15")


def test_override_needs_a_reason(tmp_path: Path) -> None:
    body = f"upper = {INCONSISTENT_UPPER}\ncr_limit = 0.2"
    expect_error(write(tmp_path, ahp_text(l4=body)), "[l4] cr_limit", "cr_override_reason")
    body = f'upper = {INCONSISTENT_UPPER}\ncr_limit = 0.2\ncr_override_reason = " "'
    expect_error(write(tmp_path, ahp_text(l4=body)), "[l4] cr_override_reason", "non-empty")
    body = f'upper = {CONSISTENT_UPPER}\ncr_override_reason = "x"'
    expect_error(write(tmp_path, ahp_text(l2=body)), "[l2] cr_override_reason", "cr_limit")


# --- malformed files --------------------------------------------------------------------


def test_non_reciprocal_matrix(tmp_path: Path) -> None:
    full = "[[1, 3, 1, 1], [3, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]]"
    expect_error(write(tmp_path, ahp_text(l2=f"matrix = {full}")), "[l2] matrix", "reciprocal")


def test_diagonal_must_be_one(tmp_path: Path) -> None:
    full = "[[2, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]]"
    expect_error(write(tmp_path, ahp_text(l1=f"matrix = {full}")), "[l1] matrix", "diagonal")


@pytest.mark.parametrize(
    ("upper", "fragment"),
    [
        ("[[10, 5, 5], [5, 5], [1]]", "Saaty"),
        ("[[2.5, 5, 5], [5, 5], [1]]", "Saaty"),
        ('[["1/10", 5, 5], [5, 5], [1]]', "Saaty"),
        ("[[0, 5, 5], [5, 5], [1]]", "not positive"),
        ("[[-3, 5, 5], [5, 5], [1]]", "not positive"),
        ('[["three", 5, 5], [5, 5], [1]]', "not a number"),
        ("[[true, 5, 5], [5, 5], [1]]", "expected a number"),
    ],
)
def test_bad_entries(tmp_path: Path, upper: str, fragment: str) -> None:
    path = write(tmp_path, ahp_text(l3=f"upper = {upper}"))
    expect_error(path, "[l3] upper a12 (time_efficiency vs energy_efficiency)", fragment)


@pytest.mark.parametrize(
    ("body", "fragment"),
    [
        ("upper = [[1, 5, 5], [5, 5]]", "[l1] upper: expected"),
        ("upper = [[1, 5], [5, 5], [1]]", "[l1] upper: row 1 must have 3 entries"),
        ("matrix = [[1, 1, 1], [1, 1, 1], [1, 1, 1]]", "[l1] matrix: expected a 4x4 matrix"),
        ("matrix = [[1, 1, 1, 1], [1, 1, 1], [1, 1, 1, 1], [1, 1, 1, 1]]", "row 2 must have 4"),
        ("upper = 5", "[l1] upper: expected"),
        ("cr_limit = 0.2", "[l1]: give exactly one of 'upper' or 'matrix'"),
        (f"upper = {CONSISTENT_UPPER}\nmatrix = [[1]]", "exactly one"),
        (f"upper = {CONSISTENT_UPPER}\ncr_limt = 0.2", "unknown field(s) cr_limt"),
    ],
)
def test_wrong_shape_or_fields(tmp_path: Path, body: str, fragment: str) -> None:
    expect_error(write(tmp_path, ahp_text(l1=body)), fragment)


@pytest.mark.parametrize("missing", ["l1", "l3", "l4_consistent", "categories"])
def test_missing_table(tmp_path: Path, missing: str) -> None:
    expect_error(write(tmp_path, ahp_text(**{missing: None})), f"missing table [{missing}]")


def test_bad_thresholds(tmp_path: Path) -> None:
    path = write(tmp_path, ahp_text(categories="obstacle_near_m = 20.0"))
    expect_error(path, "[categories]", "survivor_near_m")
    path = write(tmp_path, ahp_text(categories="obstacle_near_m = -1\nsurvivor_near_m = 20"))
    expect_error(path, "[categories] obstacle_near_m", "positive")


def test_bad_criteria_and_syntax(tmp_path: Path) -> None:
    text = ahp_text().replace(
        '"energy_efficiency", "obstacle_avoidance"', '"obstacle_avoidance", "energy_efficiency"'
    )
    expect_error(write(tmp_path, text), "criteria")
    expect_error(write(tmp_path, ahp_text() + "[l1\n"), "not valid TOML")
    expect_error(tmp_path / "absent.toml", "not found")


# --- categories -------------------------------------------------------------------------

THRESHOLDS = CategoryThresholds(obstacle_near_m=20.0, survivor_near_m=20.0)


@pytest.mark.parametrize(
    ("obstacle", "survivor", "label"),
    [
        (50.0, 100.0, 0),  # l1 far from both
        (5.0, 10.0, 1),  # l2 near obstacle and survivor
        (50.0, 10.0, 2),  # l3 near survivor, far from obstacle
        (5.0, 100.0, 3),  # l4 near obstacle, far from survivor
        (20.0, 20.0, 0),  # exactly at both thresholds: far
        (19.999, 20.0, 3),
        (20.0, 19.999, 2),
        (30.0, 10.0, 2),  # lidar max range (nothing seen) reads as far
        (math.inf, math.inf, 0),
        (0.0, 0.0, 1),
    ],
)
def test_categorize_scalars(obstacle: float, survivor: float, label: int) -> None:
    result = categorize(obstacle, survivor, THRESHOLDS)
    assert result == label and isinstance(result, int)


def test_categorize_arrays() -> None:
    obstacle = np.array([50.0, 5.0, 50.0, 5.0, 20.0])
    survivor = np.array([100.0, 10.0, 10.0, 100.0, 20.0])
    labels = categorize(obstacle, survivor, THRESHOLDS)
    assert isinstance(labels, np.ndarray) and labels.shape == (5,)
    assert labels.tolist() == [0, 1, 2, 3, 0]
    grid = categorize(np.array([[5.0], [50.0]]), np.array([10.0, 100.0]), THRESHOLDS)
    assert grid.tolist() == [[1, 3], [2, 0]]


def test_categorize_rejects_nan_and_bad_thresholds() -> None:
    with pytest.raises(ValueError, match="NaN"):
        categorize(np.array([1.0, np.nan]), 5.0, THRESHOLDS)
    with pytest.raises(ValueError, match="obstacle_near_m"):
        CategoryThresholds(obstacle_near_m=0.0, survivor_near_m=20.0)


def test_shipped_thresholds() -> None:
    assert read_ahp_file(SHIPPED).thresholds == THRESHOLDS


# --- command line -----------------------------------------------------------------------


def test_cli_prints_the_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert ahp_report.main(["--file", str(SHIPPED)]) == 0
    out = capsys.readouterr().out
    for name in ("l1", "l2", "l3", "l4", "l4_consistent", "lambda_max", "CR override: yes"):
        assert name in out
    assert "0.7230    0.724  -0.0010" in out
    l4_line = next(line for line in out.splitlines() if line.startswith("l4 "))
    consistent_line = next(line for line in out.splitlines() if line.startswith("l4_consistent"))
    assert "[in use]" in l4_line and "[not in use]" in consistent_line


def test_cli_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert ahp_report.main(["--file", str(SHIPPED), "--l4", "consistent", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    rows = report["categories"]
    assert report["l4_variant"] == "consistent"
    assert set(rows) == {"l1", "l2", "l3", "l4", "l4_consistent"}
    assert rows["l4_consistent"]["chosen"] and not rows["l4"]["chosen"]
    assert rows["l4"]["override_used"] and not rows["l4_consistent"]["override_used"]
    assert rows["l3"]["upper"] == ["1/2", "5", "1/5", "5", "1/5", "1/9"]
    for name, row in rows.items():
        assert row["table1"] == TABLE1[name[:2]]
        assert np.allclose(np.subtract(row["weights"], row["table1"]), row["diff"], atol=1e-6)


def test_cli_bad_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write(tmp_path, ahp_text(l4=f"upper = {INCONSISTENT_UPPER}"))
    assert ahp_report.main(["--file", str(path)]) == 2
    assert "cr_override_reason" in capsys.readouterr().err
