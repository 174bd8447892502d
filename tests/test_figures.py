"""Every figure manualbot writes (manualbot.plots, tracking.plots, perception.plots, recognize's
matches and the run report's figures of sim.report), rendered on realistic data and inspected: each text (titles, axis labels, tick labels, legends) lies inside the canvas, and
each visible 2-D or 3-D axis names its unit as ``[unit]``."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from matplotlib.backends.backend_agg import FigureCanvasAgg  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from manualbot.plots import figure as figure_module  # noqa: E402

# Pixels a glyph's antialiasing may reach past the edge.
TOLERANCE_PX = 1.0


@pytest.fixture()
def captured(monkeypatch: pytest.MonkeyPatch) -> list[Figure]:
    """Figures handed to save_figure, kept open for inspection."""
    figures: list[Figure] = []
    original = figure_module.save_figure

    def keep(fig: Figure, path: str | Path, dpi: int = 110, close: bool = True) -> Path:
        figures.append(fig)
        return original(fig, path, dpi=dpi, close=False)

    monkeypatch.setattr(figure_module, "save_figure", keep)
    for module in ("manualbot.plots.dmp", "manualbot.tracking.plots", "manualbot.perception.plots",
                   "manualbot.sim.report", "manualbot.sim.suite"):
        monkeypatch.setattr(f"{module}.save_figure", keep)
    yield figures
    for fig in figures:
        plt.close(fig)


def _outside(box, canvas) -> bool:  # noqa: ANN001 - matplotlib Bbox
    return (box.x0 < canvas.x0 - TOLERANCE_PX or box.y0 < canvas.y0 - TOLERANCE_PX
            or box.x1 > canvas.x1 + TOLERANCE_PX or box.y1 > canvas.y1 + TOLERANCE_PX)


def layout_problems(fig: Figure) -> list[str]:
    """Drawn texts outside the canvas, and visible axes without a ``[unit]`` label.

    Each axes' tight bounding box covers what is drawn of it (title, axis labels, the tick labels
    in view, its legend); the figure's own texts (suptitle, legends) are checked one by one."""
    if not isinstance(fig.canvas, FigureCanvasAgg):
        FigureCanvasAgg(fig)  # a figure closed after saving: give it a canvas again
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    canvas = fig.bbox
    problems = []
    for ax in fig.axes:
        if not ax.get_visible():
            continue
        box = ax.get_tightbbox(renderer)
        if box is not None and _outside(box, canvas):
            parts = [t.get_text() for t in (ax.title, ax.xaxis.label, ax.yaxis.label, *ax.get_xticklabels(),
                                            *ax.get_yticklabels()) if t.get_text() and _outside(t.get_window_extent(renderer), canvas)]
            problems.append(f"axes {ax.get_title()!r} drawn at {box.bounds}, past the canvas {canvas.bounds}: {parts}")
    for text in [*fig.texts, *([fig._suptitle] if fig._suptitle is not None else [])]:
        if text.get_visible() and text.get_text().strip() and _outside(text.get_window_extent(renderer), canvas):
            problems.append(f"clipped text {text.get_text()!r}")
    for legend in fig.legends:
        if _outside(legend.get_window_extent(renderer), canvas):
            problems.append("clipped figure legend")
    for ax in fig.axes:
        if not ax.get_visible() or not ax.axison:
            continue
        labels = {"x": ax.get_xlabel(), "y": ax.get_ylabel()}
        if ax.name == "3d":
            labels["z"] = ax.get_zlabel()
        elif not any(t.get_visible() and t.get_text() for t in ax.get_xticklabels()):
            del labels["x"]  # a shared x axis whose numbers (and unit) are on the panel below
        for axis, label in labels.items():
            if not ("[" in label and "]" in label):
                problems.append(f"axes {ax.get_title()!r}: {axis} label {label!r} has no [unit]")
    return problems


def hand_trajectory(noise: float = 0.0, seed: int = 0):  # noqa: ANN201 - HandTrajectory
    """The synthetic dispensing-water demonstration's ground-truth hand path (no rendering)."""
    from manualbot.tracking import HandTrajectory
    from manualbot.sim.demonstrator import demo_truth

    t, truth = demo_truth("dispensing-water", seed=seed)
    rng = np.random.default_rng(seed)
    jitter = [rng.normal(0.0, noise, truth.B.shape) for _ in range(3)]
    return HandTrajectory(t, truth.B + jitter[0], truth.I + jitter[1], truth.T + jitter[2]), truth


def test_dmp_figures(tmp_path: Path, captured: list[Figure]) -> None:
    from manualbot.learn import learn_and_replay
    from manualbot.reference_motion import reach_demonstration

    reach = reach_demonstration()
    report = learn_and_replay(reach.t, reach.Y, reach.columns, tmp_path, units=reach.units)
    assert len(captured) == 3
    for fig in captured:
        assert layout_problems(fig) == []
    for name in ("fig_reproduction", "fig_adapted", "fig_goal_change"):
        assert Path(report.files[name]).stat().st_size > 10_000
    # the reproduction panels carry each column's own unit
    ylabels = {ax.get_ylabel() for ax in captured[0].axes if ax.axison}
    assert {"x [m]", "angle [rad]", "ox [1]", "dist [m]"} <= ylabels


def test_tracking_figures(tmp_path: Path, captured: list[Figure]) -> None:
    from manualbot.segmentation import segment_task
    from manualbot.tracking.plots import plot_segmentation, plot_trajectory_3d

    tracked, truth = hand_trajectory(noise=0.002)
    exact, _ = hand_trajectory()
    plot_trajectory_3d(tracked, tmp_path / "hand_3d.png", exact)
    seg = segment_task(exact)
    plot_segmentation(seg, tmp_path / "segments.png", truth.segments)
    assert len(captured) == 2
    for fig in captured:
        assert layout_problems(fig) == []
    # ground truth is drawn after (above) the tracked paths
    ax3d = captured[0].axes[0]
    orders = [(line.get_label(), line.get_zorder()) for line in ax3d.get_lines()]
    assert max(z for lab, z in orders if "tracked" in lab) < min(z for lab, z in orders if "tracked" not in lab)


def test_perception_figures(tmp_path: Path, captured: list[Figure]) -> None:
    from manualbot.perception import PointCloud, segment_frame
    from manualbot.perception.plots import plot_clusters, plot_frame, plot_vfh

    # camera frame (x right, y down, z forward), metres: a table 30 cm below the camera and two
    # cans standing on it, their camera-facing halves sampled like a depth sensor sees them
    rng = np.random.default_rng(1)
    n = 30000
    table = np.column_stack([rng.uniform(-0.4, 0.4, n), np.full(n, 0.3), rng.uniform(0.6, 1.3, n)])
    cans = []
    for x0, z0 in ((-0.15, 0.9), (0.15, 1.0)):
        a = rng.uniform(np.pi, 2 * np.pi, 4000)
        cans.append(np.column_stack([x0 + 0.04 * np.cos(a), rng.uniform(0.18, 0.3, 4000), z0 + 0.04 * np.sin(a)]))
    keep = ~np.any([(np.abs(table[:, 0] - x0) < 0.045) & (np.abs(table[:, 2] - z0) < 0.045)
                    for x0, z0 in ((-0.15, 0.9), (0.15, 1.0))], axis=0)
    pts = np.vstack([table[keep], *cans]) + rng.normal(0.0, 0.001, (keep.sum() + 8000, 3))
    cloud = PointCloud(pts.astype(np.float32))
    frame = segment_frame(cloud, min_cluster_size=30)
    assert len(frame.clusters) >= 2
    figs = [plot_clusters(cloud, frame.clusters, path=tmp_path / "clusters.png"),
            plot_vfh([c.vfh for c in frame.clusters], labels=[f"cluster {k}" for k in range(len(frame.clusters))],
                     path=tmp_path / "vfh.png"),
            plot_frame(cloud, frame.clusters, path=tmp_path / "frame")]
    for fig in figs:
        assert layout_problems(fig) == []
        plt.close(fig)
    # the exact name asked for, even without an extension
    assert (tmp_path / "frame").stat().st_size > 10_000 and not (tmp_path / "frame.png").exists()


def test_layout_check_catches_a_clipped_title() -> None:
    """The inspection itself: a title pushed past the edge and a unitless axis are reported."""
    fig = plt.figure(figsize=(3, 2))
    ax = fig.add_subplot()
    ax.plot([0, 1], [0, 1])
    ax.set_title("a very long title that cannot fit into a three inch wide figure at all")
    ax.set_xlabel("time")
    ax.set_ylabel("q [rad]")
    problems = layout_problems(fig)
    plt.close(fig)
    assert any("past the canvas" in p for p in problems)
    assert any("x label 'time' has no [unit]" in p for p in problems)


def test_recognition_figure(tmp_path: Path) -> None:
    """`recognize --plot`: clusters with the posed models (camera x, y in m) and the VFHs."""
    from manualbot.perception import PointCloud
    from manualbot.perception import meshes as M
    from manualbot.perception.database import build_database
    from manualbot.perception.recognition import plot_matches, recognize

    db = build_database({"cup": M.cup(), "box": M.box()}, views=20, min_elevation=0.0)
    table = M.Mesh(np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]), "table")
    box_at = np.eye(4)
    box_at[0, 3] = 0.15
    scene = M.merge([table, M.cup(), M.box().transformed(box_at)])
    view = M.scan_poses(scene, M.look_at(np.array([0.0, -0.7, 0.7]), np.zeros(3)), seed=5)[0]
    dets = recognize(PointCloud(view.points), db)
    assert sorted(d.label for d in dets) == ["box", "cup"]
    fig = plot_matches(dets, db, str(tmp_path / "matches"))
    assert layout_problems(fig) == []
    assert (tmp_path / "matches").stat().st_size > 10_000


def test_run_report_figures(tmp_path: Path, captured: list[Figure]) -> None:
    """The report of a real run (simulated, minimum-jerk motions) with the demonstration's
    ground-truth hand path and its segmentation: joints, segmentation, TCP paths, perception, strip."""
    from manualbot.execute.learning import learn
    from manualbot.segmentation import segment_task
    from manualbot.sim.report import write_report
    from manualbot.sim.trials import execute_once
    from manualbot.task_folder import load_task

    knowledge = learn(load_task("dispensing-water"), 0, None, demonstration=False)
    hand, _ = hand_trajectory()
    knowledge.hand, knowledge.segmentation = hand, segment_task(hand)
    res, art = execute_once(knowledge, None, 0, record=True)
    assert res.success, res.failure
    write_report(tmp_path, knowledge, res, art)
    names = ["fig_joints.png", "fig_demo_segmentation.png", "fig_dmp_paths.png", "fig_perception.png", "strip.png"]
    assert len(captured) == len(names)
    for fig in captured:
        assert layout_problems(fig) == [], fig.get_suptitle() or fig.axes[0].get_title()
    for name in names:
        assert (tmp_path / name).stat().st_size > 10_000, name
    assert not list(tmp_path.glob(".*.tmp*"))  # written atomically, no temporaries left


def test_suite_figure(tmp_path: Path, captured: list[Figure]) -> None:
    """The suite's bar chart (`manualbot eval --all`), with long task names and one row under the bar."""
    from manualbot.sim.suite import SuiteRow, write_suite_report

    rows = [SuiteRow("dispensing-water", 50, 50, 0.0018, 0.0022), SuiteRow("open-microwave-door", 50, 50, 0.0017, None),
            SuiteRow("brewing-coffee", 50, 36, 0.0021, 0.005, {"execution": 14})]
    paths = write_suite_report(tmp_path, rows, {"trials": 50})
    assert len(captured) == 1 and layout_problems(captured[0]) == []
    assert paths["chart"].stat().st_size > 10_000


# The modules that draw figures, and the test above that renders each one's.
FIGURE_MODULES = {"plots/dmp.py": "test_dmp_figures", "tracking/plots.py": "test_tracking_figures",
                  "perception/plots.py": "test_perception_figures", "perception/recognition.py": "test_recognition_figure",
                  "sim/report.py": "test_run_report_figures", "sim/suite.py": "test_suite_figure"}


def test_every_figure_module_is_rendered_here() -> None:
    """A module that makes a figure (matplotlib, or the project's new_figure) must be listed above."""
    package = Path(__file__).resolve().parents[1] / "python" / "manualbot"
    drawing = {str(p.relative_to(package)) for p in package.rglob("*.py")
               if p.name != "figure.py" and any(s in p.read_text() for s in ("new_figure(", "plt.figure(", "plt.subplots(", ".savefig("))}
    assert drawing == set(FIGURE_MODULES)
    assert all(name in globals() for name in FIGURE_MODULES.values())
