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


def pair_rule(selector: str | Path) -> str:
    """The rule (``"field=value,..."``, :meth:`~torchrl_hvac.transforms.closed_loop.Reanchor.parse`)
    chosen for the pair of ``selector`` (a checkpoint path); ``""``, the default rule, where its
    report holds none or there is no report.

    Raises:
        ValueError: for a report that is not JSON, or whose rule is not a string.
    """
    path = pair_report(selector)
    if not path.is_file():
        return ""
    try:
        report = json.loads(path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"the pair's report {path} is not JSON: {err}") from None
    entry = report.get(REPORT_KEY) if isinstance(report, dict) else None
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
    path = pair_report(selector)
    if not path.is_file():
        raise ValueError(
            f"no report {path} beside the selector {selector}: the rule is kept in the report "
            "torchrl-hvac pretrain writes"
        )
    report = json.loads(path.read_text())
    earlier = report.get(REPORT_KEY)
    report[REPORT_KEY] = {"rule": rule, **evidence}
    if earlier is not None:  # the choices before it, newest first, for the record
        report[REPORT_KEY]["earlier"] = earlier
    return write_json(path, report)
