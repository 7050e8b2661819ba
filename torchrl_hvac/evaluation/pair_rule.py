"""The closed loop's rule chosen for a trained predictor and selector, kept in the pair's report.

A re-anchoring rule (:class:`~torchrl_hvac.transforms.closed_loop.Reanchor`) is code, but its
margin for the controller is a setting that suits one building and one controller and not
another (docs/predictor.md, "A margin while the sensor is distrusted"). So it is chosen per
pair, on the July validation week, by a rule fixed in advance (:func:`adopt`), and kept beside
the weights in the pair's report (``<name>.json`` next to ``<name>_selector.pt``, written by
``torchrl-hvac pretrain``) under :data:`REPORT_KEY`. The sweep and ``torchrl-hvac evaluate``
run the cells behind the closed loop under it unless ``--reanchor`` says otherwise; a pair
without one runs the default ``Reanchor()``. Retraining a pair writes a new report, and the
rule goes with the old one: it was chosen for those weights.

``python benchmarks/reanchor_attacks.py --adopt`` measures the candidates and writes the choice.

A rule with the meter check (``meter_k``) needs the building's meter model
(:class:`~torchrl_hvac.transforms.MeterModel`). The RC env's is its nameplate; any other
building's is fitted to its meter, and is kept in the same report under :data:`METER_KEY`
(:func:`pair_meter`): ``torchrl-hvac pretrain`` fits it on the pair's training days, and
``torchrl-hvac fit-meter`` fits it for a pair trained before the meter check. Where a report
holds one, the meter check reads it, on RC too.

Examples:
    >>> from torchrl_hvac.evaluation.pair_rule import adopt
    >>> adopt({"shipped": {"clean": 0.9, "iid0.8": 2.2, "hold": 2.7},
    ...        "margin_k=0.5": {"clean": 0.9, "iid0.8": 2.4, "hold": 1.7},
    ...        "margin_k=0.1": {"clean": 0.9, "iid0.8": 2.0, "hold": 2.1}}, "shipped")
    'margin_k=0.1'
"""

from __future__ import annotations

import json
from pathlib import Path

from torchrl_hvac._io import write_json

#: The key of the chosen rule in a pair's report.
REPORT_KEY = "reanchor"
#: The key of the building's fitted meter model in a pair's report (the meter check's,
#: ``Reanchor(meter_k=...)``).
METER_KEY = "meter"
#: How far a candidate may raise θ without faults over the baseline's, pp.
CLEAN_PP = 0.05
#: How far it may raise θ in any faulty scenario, pp.
FAULTY_PP = 0.1
#: The scenario whose θ picks among the candidates that pass (the held value, the attack the
#: margin is for).
AIM = "hold"


def pair_report(selector: str | Path) -> Path:
    """The report beside a selector checkpoint: ``DIR/NAME.json`` for ``DIR/NAME_selector.pt``."""
    selector = Path(selector)
    return selector.with_name(selector.name.removesuffix(".pt").removesuffix("_selector") + ".json")


def _entry(selector: str | Path, key: str):
    """``(report path, its entry under key)``; the entry is ``None`` where there is no
    report or it holds none."""
    path = pair_report(selector)
    if not path.is_file():
        return path, None
    report = _load(path)
    return path, report.get(key) if isinstance(report, dict) else None


def _load(path: Path):
    """The JSON of the report at ``path``.

    Raises:
        ValueError: for one that is not JSON.
    """
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"the pair's report {path} is not JSON: {err}") from None


def pair_rule(selector: str | Path) -> str:
    """The rule (``"field=value,..."``, :meth:`~torchrl_hvac.transforms.closed_loop.Reanchor.parse`)
    chosen for the pair of ``selector`` (a checkpoint path); ``""``, the default rule, where its
    report holds none or there is no report.

    Raises:
        ValueError: for a report that is not JSON, or whose rule is not a string.
    """
    path, entry = _entry(selector, REPORT_KEY)
    if entry is None:
        return ""
    rule = entry.get("rule") if isinstance(entry, dict) else None
    if not isinstance(rule, str):
        raise ValueError(
            f"{path}: {REPORT_KEY!r} must be {{'rule': 'field=value,...', ...}}, got {entry!r}"
        )
    return rule


def adopt(
    theta: dict[str, dict[str, float]],
    baseline: str,
    *,
    clean_pp: float = CLEAN_PP,
    faulty_pp: float = FAULTY_PP,
    aim: str = AIM,
) -> str:
    """The candidate rule to adopt, or ``baseline`` where none may be.

    A candidate may be adopted when, against the baseline, its θ without faults (scenario
    ``"clean"``) rises by at most ``clean_pp`` and its θ in every other scenario by at most
    ``faulty_pp``; of those, the one with the lowest θ in ``aim`` is adopted.

    Args:
        theta: ``{rule: {scenario: θ %}}``, every rule measured in the same scenarios, which
            include ``"clean"`` and ``aim``.
        baseline: the rule the others are measured against (a key of ``theta``).

    Keyword Args:
        clean_pp: see above. Defaults to :data:`CLEAN_PP`.
        faulty_pp: see above. Defaults to :data:`FAULTY_PP`.
        aim: see above. Defaults to :data:`AIM`.

    Raises:
        ValueError: for a baseline not in ``theta``, or rules measured in other scenarios
            than the baseline, or scenarios without ``"clean"`` or ``aim``.
    """
    if baseline not in theta:
        raise ValueError(f"the baseline {baseline!r} is not among the rules {list(theta)}")
    base = theta[baseline]
    if not {"clean", aim} <= set(base):
        raise ValueError(
            f"choosing a rule needs the scenarios 'clean' and {aim!r}, got {sorted(base)}"
        )
    for rule, row in theta.items():
        if set(row) != set(base):
            raise ValueError(
                f"rule {rule!r} was measured in {sorted(row)}, the baseline in {sorted(base)}"
            )

    def passes(row: dict[str, float]) -> bool:
        return all(
            row[s] <= base[s] + (clean_pp if s == "clean" else faulty_pp) + 1e-9 for s in base
        )

    candidates = [rule for rule, row in theta.items() if rule != baseline and passes(row)]
    return min(candidates, key=lambda rule: theta[rule][aim], default=baseline)


def write_pair_rule(selector: str | Path, rule: str, evidence: dict) -> Path:
    """Keeps ``rule`` in the pair's report of ``selector`` with ``evidence`` (how it was
    chosen), and the choice it replaces under ``"earlier"``; the report must exist
    (``torchrl-hvac pretrain`` writes it).

    Raises:
        ValueError: for a selector without a report, or a rule that does not parse.
    """
    from torchrl_hvac.transforms.closed_loop import Reanchor

    Reanchor.parse(rule)
    return _keep(selector, REPORT_KEY, {"rule": rule, **evidence}, "the rule")


def pair_meter(selector: str | Path):
    """The meter model fitted for the building of the pair of ``selector`` (a checkpoint
    path), kept in its report under :data:`METER_KEY` (``torchrl-hvac pretrain`` fits it on
    its training days, ``torchrl-hvac fit-meter`` on a pair trained before); ``None`` where
    there is none.

    Raises:
        ValueError: for a report that is not JSON, or whose meter entry is not a model
            (:meth:`~torchrl_hvac.transforms.MeterModel.from_dict`).
    """
    from torchrl_hvac.transforms.meter import MeterModel

    path, entry = _entry(selector, METER_KEY)
    if entry is None:
        return None
    return MeterModel.from_dict(entry, f"{path}: {METER_KEY!r}")


def write_pair_meter(selector: str | Path, model, evidence: dict) -> Path:
    """Keeps the meter ``model`` (a :class:`~torchrl_hvac.transforms.MeterModel`) in the
    pair's report of ``selector``, with ``evidence`` (what it was fitted on, its error), and
    the model it replaces under ``"earlier"``; the report must exist.

    Raises:
        ValueError: for a selector without a report.
    """
    return _keep(selector, METER_KEY, {**model.as_dict(), **evidence}, "the meter model")


def read_pair_report(selector: str | Path, what: str) -> tuple[Path, dict]:
    """``(path, report)`` of the pair of ``selector``, which must have one: ``what`` is kept
    in it.

    Raises:
        ValueError: where there is no report, or it is not a JSON object.
    """
    path = pair_report(selector)
    if not path.is_file():
        raise ValueError(
            f"no report {path} beside the selector {selector}: {what} is kept in the report "
            "torchrl-hvac pretrain writes"
        )
    report = _load(path)
    if not isinstance(report, dict):
        raise ValueError(f"the pair's report {path} is not a JSON object")
    return path, report


def _keep(selector: str | Path, key: str, entry: dict, what: str) -> Path:
    """Writes ``entry`` under ``key`` of the pair's report, the one it replaces under its
    ``"earlier"``."""
    path, report = read_pair_report(selector, what)
    earlier = report.get(key)
    report[key] = entry
    if earlier is not None:  # the choices before it, newest first, for the record
        report[key]["earlier"] = earlier
    return write_json(path, report)
