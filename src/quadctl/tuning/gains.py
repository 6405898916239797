"""A controller's gains taken from a tuning's front point, for the studies that fly them.

A campaign's or a margins study's ``[controllers.NAME]`` table may name the output folder of a
``quadctl tune`` and a budget of its effort ladder instead of (or under) gains written by hand::

    [controllers.lqr]
    from_tune = "quadctl-out/tune/crazyflie"   # relative to the file that names it
    budget = 2.0                               # a budget of the tuning's front (N s^0.5)

The table's gains are then the front point's (the best candidate of NAME within that budget,
``results.json``), with the table's other keys on top. What the tuning flew (its preset, rung of
the plant ladder and vehicle, from ``tuning.json``) is returned beside the gains: a study may fly
the gains on another rung or vehicle than the one they were tuned on (the cost of a simplified design
model, issue 23's model-mismatch axis), and says so; only the preset must match, because the gains
belong to its readings of the paper.
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any

from quadctl.errors import ConfigError
from quadctl.files import read_bytes, read_json
from quadctl.plants.ladder import PLANT_NAMES
from quadctl.tuning.space import OUTER_LOOP

#: Keys of a [controllers.NAME] table that take its gains from a tuning's front point.
TUNE_KEYS: tuple[str, ...] = ("from_tune", "budget")


def uses_tuning(table: Any) -> bool:
    """Whether a [controllers.NAME] table takes its gains from a tuning (it has ``from_tune``)."""
    return isinstance(table, dict) and "from_tune" in table


def tuned_gains(name: str, table: dict[str, Any], base_dir: Path, preset: str, study: str = "margins"
                ) -> tuple[dict[str, Any], dict[str, Any], dict[str, str]]:
    """The gains of the [controllers.NAME] ``table`` with ``from_tune = "DIR"`` and ``budget = B``: the front point
    of NAME at budget B in DIR/results.json, then the table's other keys on top; what identifies them,
    ``from_tune`` (the folder), ``budget`` and ``sha256`` (of results.json); and what they were tuned on,
    ``plant`` and ``vehicle`` (the tuning's rung of the plant ladder and vehicle, '' for its preset's).

    ``preset`` is the study's; a tuning of another preset is refused (``study``: the table naming it in the
    message, e.g. ``margins`` or ``campaign``). ConfigError naming the field otherwise.
    """
    where = f"controllers.{name}"
    table = dict(table)
    folder, budget = table.pop("from_tune"), table.pop("budget", None)
    if not isinstance(folder, str) or not folder.strip():
        raise ConfigError(f"{where}.from_tune: expected the output folder of a quadctl tune, got {folder!r}")
    if isinstance(budget, bool) or not isinstance(budget, (int, float)) or not math.isfinite(budget) or budget <= 0:
        raise ConfigError(f"{where}.budget: expected the effort budget of a front point of the tuning (a finite "
                          f"number > 0, N s^0.5), got {budget!r}")
    root = Path(folder).expanduser()
    root = root if root.is_absolute() else (base_dir / root).resolve()
    results = root / "results.json"
    try:
        data = read_json(results, "tuning results")
    except ConfigError as exc:
        raise ConfigError(f"{where}.from_tune: {exc}") from None
    tuned_on: dict[str, Any] = {}
    manifest = root / "tuning.json"
    if manifest.exists():
        found = read_json(manifest, "tuning manifest").get("tune")
        tuned_on = found if isinstance(found, dict) else {}
    if isinstance(tuned_on.get("preset"), str) and tuned_on["preset"] != preset:
        raise ConfigError(f"{where}.from_tune: {root} was tuned on the {tuned_on['preset']!r} preset; set "
                          f"{study}.preset = {tuned_on['preset']!r} (the gains belong to its readings)")
    points = (data.get("fronts") or {}).get(name) if isinstance(data, dict) else None
    if not isinstance(points, list) or not points:
        raise ConfigError(f"{where}.from_tune: {results} has no front of {name!r}")
    budgets = [p.get("budget") for p in points if isinstance(p, dict)]
    point = next((p for p, b in zip(points, budgets, strict=True) if isinstance(b, (int, float))
                  and math.isclose(b, budget, rel_tol=1e-9)), None)
    if point is None:
        raise ConfigError(f"{where}.budget = {budget:g}: the front of {name!r} in {results} has no point at that "
                          f"budget; it has {', '.join(f'{b:g}' for b in budgets if isinstance(b, (int, float)))}")
    config = point.get("config")
    if not isinstance(config, dict):
        raise ConfigError(f"{where}.budget = {budget:g}: no candidate of {name!r} kept within that budget in "
                          f"{results}")
    source = {"from_tune": str(root), "budget": float(budget),
              "sha256": hashlib.sha256(read_bytes(results, "tuning results")).hexdigest()}
    flown = {"plant": str(tuned_on.get("plant", PLANT_NAMES[0])), "vehicle": str(tuned_on.get("vehicle", "") or "")}
    merged = {**config, **table}
    if isinstance(config.get(OUTER_LOOP), dict) and isinstance(table.get(OUTER_LOOP), dict):
        merged[OUTER_LOOP] = {**config[OUTER_LOOP], **table[OUTER_LOOP]}  # the table's keys on top here too
    return merged, source, flown


__all__ = ["TUNE_KEYS", "tuned_gains", "uses_tuning"]
