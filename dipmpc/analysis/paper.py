"""The paper's published indicators (Table 1, section 3.4) and their reproduction on DeepMimic's mocap clips.

The paper's gait and run are DeepMimic's ``walk`` and ``run`` clips (:mod:`dipmpc.mocap`); "arms tied" is the same
clip with the shoulders and elbows held at neutral. :func:`analyse` computes the indicators and result rows,
:func:`format_table` prints the rows beside the paper's values, and :func:`explain_differences` says, with the
measured numbers, where and why they differ.
"""

from __future__ import annotations

from .. import mocap
from .indicators import MotionIndicators, configuration_indicators

#: Table 1: Pearson's ρ between the lower- and upper-body CoM trajectories, by (clip, arms).
PAPER_RHO = {("walk", "tied"): 0.9701, ("walk", "free"): 0.9255, ("run", "tied"): 0.9972, ("run", "free"): 0.9878}
#: The paper's names of the four movements.
PAPER_MOVEMENTS = {
    ("walk", "tied"): "Gait with arms tied to the body",
    ("walk", "free"): "Gait with arms moving naturally",
    ("run", "tied"): "Run with arms tied to the body",
    ("run", "free"): "Run with arms moving naturally",
}
#: Section 3.4, natural gait (walk, arms free) only: k as fractions, leans in degrees.
PAPER_NATURAL_GAIT = {
    "k1_range": (0.69, 0.73),
    "k2_range": (0.20, 0.26),
    "lean1_range_deg": (-6.0, 8.0),
    "lean2_range_deg": (-6.0, 6.0),
}
#: The (clip, arms) conditions of the paper, in its Table 1 order.
PAPER_CONDITIONS = tuple(PAPER_RHO)
_POSITIVE_LEAN = {"sagittal": "forward", "frontal": "to the left"}


def clip_indicators(clip: str | mocap.MocapClip, arms: str = "free", plane: str = "sagittal") -> MotionIndicators:
    """The indicators of a DeepMimic clip (name, path or loaded clip) on :func:`~dipmpc.mocap.deepmimic_humanoid`."""
    robot = mocap.deepmimic_humanoid()
    clip = clip if isinstance(clip, mocap.MocapClip) else mocap.load_clip(clip)
    return configuration_indicators(robot, clip.time_s, clip.configurations(robot, arms), plane=plane)


def movement_label(motion: str, arms: str) -> str:
    """The paper's name of a condition, or ``"<clip>, arms <arms>"`` for clips the paper did not record."""
    return PAPER_MOVEMENTS.get((motion, arms), f"{motion}, arms {arms}")


def clip_row(motion: str, arms: str, indicators: MotionIndicators) -> dict:
    """One result row (for JSON): ``motion``, ``arms``, ``rho``, ``paper_rho`` (``None`` if the paper has none),
    ``k1_range``, ``k2_range``, ``lean1_range_deg``, ``lean2_range_deg``, then the rest of the summary."""
    summary = indicators.summary()
    keys = ("rho", "k1_range", "k2_range", "lean1_range_deg", "lean2_range_deg")
    row = {"motion": motion, "arms": arms} | {key: summary.pop(key) for key in keys}
    row["paper_rho"] = PAPER_RHO.get((motion, arms))
    return row | summary


def _range(values, scale: float = 1.0, digits: int = 1) -> str:
    low, high = (scale * v for v in values)
    return f"{low:+.{digits}f}..{high:+.{digits}f}" if min(low, high) < 0 else f"{low:.{digits}f}-{high:.{digits}f}"


def _columns(cells: list[str], widths: list[int]) -> str:
    """Cells padded to their widths, the first left-aligned, the others right-aligned, two spaces apart."""
    return "  ".join(f"{c:<{w}}" if i == 0 else f"{c:>{w}}" for i, (c, w) in enumerate(zip(cells, widths))).rstrip()


def _table(header: list[str], body: list[list[str]]) -> list[str]:
    widths = [max(len(row[i]) for row in [header, *body]) for i in range(len(header))]
    return [_columns(row, widths) for row in [header, *body]]


def format_table(rows: list[dict]) -> str:
    """Our rows beside the paper's: Table 1 (ρ), then the k and lean ranges of section 3.4."""
    table1 = []
    for row in rows:
        paper = row["paper_rho"]
        table1.append([
            movement_label(row["motion"], row["arms"]),
            "-" if paper is None else f"{paper:.4f}",
            f"{row['rho']:.4f}",
            "-" if paper is None else f"{row['rho'] - paper:+.4f}",
        ])  # fmt: skip
    paper = PAPER_NATURAL_GAIT
    ranges = [[
        "paper: natural gait", _range(paper["k1_range"], 100, 0), _range(paper["k2_range"], 100, 0),
        _range(paper["lean1_range_deg"], 1, 0), _range(paper["lean2_range_deg"], 1, 0),
    ]]  # fmt: skip
    for row in rows:
        ranges.append([
            movement_label(row["motion"], row["arms"]), _range(row["k1_range"], 100), _range(row["k2_range"], 100),
            _range(row["lean1_range_deg"]), _range(row["lean2_range_deg"]),
        ])  # fmt: skip
    return "\n".join([
        f"Table 1: Pearson's rho between the lower- and upper-body CoM trajectories ({rows[0]['coordinate']})",
        *_table(["movement", "paper", "dipmpc", "diff"], table1),
        "",
        f"Section 3.4: k = d / l (%) and lean (deg from the vertical, + {_POSITIVE_LEAN[rows[0]['plane']]}) of each "
        f"rod, {rows[0]['plane']} plane",
        *_table(["movement", "k1 %", "k2 %", "lean1 deg", "lean2 deg"], ranges),
    ])  # fmt: skip


def _order(rows_by_condition: dict, first: tuple, second: tuple) -> str | None:
    if first in rows_by_condition and second in rows_by_condition:
        a, b = rows_by_condition[first]["rho"], rows_by_condition[second]["rho"]
        relation = ">=" if a >= b else "<"
        return f"{first[0]} {first[1]} {a:.4f} {relation} {second[0]} {second[1]} {b:.4f}"
    return None


def explain_differences(rows: list[dict]) -> list[str]:
    """Where and why our numbers differ from the paper's, one paragraph per point, with the measured numbers.

    The points on ρ, k and leans are made for the clips the paper has counterparts of (walk, run).
    """
    robot = mocap.deepmimic_humanoid()
    model = robot.model
    standing = robot.pendulum_state(robot.q_standing).sagittal
    pelvis_kg = model.inertias[1].mass  # the free-flyer body: DeepMimic's base and root (pelvis) links
    chest_kg = model.inertias[model.getJointId("chest_yaw")].mass
    clips = list(dict.fromkeys((r["motion"], r["frames"], r["duration_s"]) for r in rows))
    recorded = ", ".join(f"{m}: {n} frames over {t:.2f} s ({(n - 1) / t:.0f} Hz)" for m, n, t in clips)
    cycles = [m for m, _, _ in clips if m in ("walk", "run")]
    if cycles:
        recorded += f"; {' and '.join(cycles)} {'is' if len(cycles) == 1 else 'are'} one gait cycle"
    notes = [
        "Subject and data: the paper measured one 1.65 m, 55.3 kg woman with Vicon and a 15-segment model with "
        f"Dempster's anthropometry; we play DeepMimic's clips ({recorded}) on "
        f"DeepMimic's {robot.total_mass_kg:.0f} kg character, whose segments are round masses (pelvis "
        f"{pelvis_kg:.0f} kg, a single {chest_kg:.0f} kg chest for the trunk)."
    ]
    if any(r["arms"] == "tied" for r in rows):
        notes.append(
            "Tied arms: the paper's subject walked and ran with her arms tied, a different motion of the whole body. "
            "Ours is the same clip with shoulders and elbows held at neutral, so legs and trunk move exactly as with "
            "free arms and the tied-free gap is the arms' own contribution only."
        )
    compared = [r for r in rows if r["paper_rho"] is not None]
    if not compared:
        return notes
    by_condition = {(r["motion"], r["arms"]): r for r in compared}
    orders = [o for o in (_order(by_condition, ("walk", "tied"), ("walk", "free")),
                          _order(by_condition, ("run", "tied"), ("run", "free")),
                          _order(by_condition, ("run", "free"), ("walk", "free"))) if o]  # fmt: skip
    ordering = (
        f" The paper's ordering (tied above free, run above walk) "
        f"{'holds' if all('>=' in o for o in orders) else 'does not fully hold'}: {'; '.join(orders)}."
        if orders else ""
    )  # fmt: skip
    rhos = "; ".join(f"{r['motion']} {r['arms']} {r['rho']:.4f} vs {r['paper_rho']:.4f}" for r in compared)
    excursions = "; ".join(
        f"{r['motion']} {r['arms']} {1e3 * r['lower_peak_to_peak_m']:.0f} / {1e3 * r['upper_peak_to_peak_m']:.0f} mm "
        f"peak to peak, difference {1e3 * r['difference_rms_m']:.1f} mm rms"
        for r in compared
    )
    lagged = [r for r in compared if r["upper_lag_s"] != 0.0]
    phase = (
        "The paper saw the two trajectories in phase; ours are not always: the upper CoM trails the lower by "
        + "; ".join(
            f"{r['motion']} {r['arms']} {1e3 * r['upper_lag_s']:.0f} ms (rho {r['rho_at_lag']:.4f} once shifted back)"
            for r in lagged
        )
        if lagged else "As in the paper, the two trajectories are in phase (no shift by whole frames raises rho)"
    )  # fmt: skip
    notes.append(
        f"rho (ours vs paper): {rhos}.{ordering} Vertical CoM excursions (lower / upper): {excursions}. "
        f"{phase}."
    )
    if compared[0]["plane"] != "sagittal":
        notes.append("k and leans: the paper's are in the sagittal plane, these are not; they do not compare.")
        return notes
    notes.append(
        f"k1 (paper 69-73 %): at the standing posture our k1 = {100 * standing.k1:.0f} %: DeepMimic's legs carry "
        f"{robot.lower_mass_kg - pelvis_kg:.0f} of its {robot.lower_mass_kg:.0f} kg lower body, which puts the "
        "lower CoM lower on the ankle-hip rod than Dempster's proportions do; in motion the ankle point (the "
        "mid-point of both ankle joints, DESIGN §1) rises with the swing foot and shortens d1 further."
    )
    notes.append(
        f"k2 (paper 20-26 %): at the standing posture our k2 = {100 * standing.k2:.0f} %: the {chest_kg:.0f} kg "
        f"chest is most of the {robot.upper_mass_kg:.0f} kg upper body and puts its CoM about half-way up the "
        "hip-head rod, where the paper's subject had it at a quarter."
    )
    residual = max(r["hip_residual_max_m"] for r in compared)
    notes.append(
        "Leans (paper -6..+8 and -6..+6 deg, natural gait): rod 1 pivots at the mid-point of both ankle joints; "
        "while the swing foot trails, that point lags behind the body and rod 1 leans forward (a runner leans "
        f"forward throughout). Rod 2 starts at the top of rod 1, which then lies up to {residual:.2f} m from the "
        "real hip (the map's residual), so rod 2 leans back about as far to reach the upper CoM. The paper does not "
        "say which point it took as the pivot in single support."
    )
    return notes


def conditions_for(clip: str, arms: str | None) -> list[tuple[str, str]]:
    """The (clip, arms) pairs to analyse: both arm conditions, tied first as in Table 1, unless one is chosen."""
    if arms is not None and arms not in mocap.ARMS:
        raise mocap.MocapError(f"arms must be one of {mocap.ARMS}, got {arms!r}")
    return [(clip, a) for a in (("tied", "free") if arms is None else (arms,))]


def analyse(conditions, plane: str = "sagittal", progress=None) -> tuple[dict[str, MotionIndicators], list[dict]]:
    """Indicators and result rows of (clip, arms) conditions; ``progress`` wraps the iteration (e.g. ``tqdm``).

    Returns the indicators keyed by :func:`movement_label` (for :func:`~dipmpc.analysis.figures.write_figures`)
    and the rows (:func:`clip_row`) in the same order. A clip given as a path is reported under its file stem.
    """
    motions, rows, clips = {}, [], {}
    for clip_name, arms in conditions if progress is None else progress(conditions):
        if clip_name not in clips:
            clips[clip_name] = mocap.load_clip(clip_name)
        clip = clips[clip_name]
        indicators = clip_indicators(clip, arms, plane)
        motions[movement_label(clip.name, arms)] = indicators
        rows.append(clip_row(clip.name, arms, indicators))
    return motions, rows
