"""How well an estimator tells faulty readings from healthy ones, minute by minute.

A *decision* is a minute at which the estimator chose between the reading and its own proposal
(``("proposal","use_predicted")``): every minute for the closed-loop history
(:class:`~torchrl_hvac.transforms.ClosedLoopEstimate` writes the step's minutes when the
stack keeps them), the last minute of each control step for the paper's open-loop stack and
the Hampel filter, which judge only the reading the controller reads. A decision is positive
when the reading was rejected; it is a true positive when a fault model corrupted that minute's
reading (``("sensor","fault")``). Over a run:

* ``precision`` = TP / (TP + FP), ``recall`` = TP / (TP + FN), over the decisions;
* ``recall_material``: the recall over the faulty decisions whose reading was more than
  ``material_k`` (0.5 K) off the truth, since a ramp's first minutes or a held value that
  happens to equal the truth are not worth rejecting;
* an *episode* is a run of consecutive faulty minutes of one sensor (the per-minute fault
  series, whatever the decisions); ``detected`` is the share of episodes with at least one
  rejected faulty decision, ``delay_minutes`` the mean minutes from an episode's first faulty
  minute to its first rejection, over the detected episodes.

``None`` where a ratio has no denominator (no faults, no rejections).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

from torchrl_hvac import keys

#: A faulty reading this far from the truth (K) or more is one a detector must catch.
MATERIAL_K = 0.5


class DetectionCounter:
    """Accumulates detection counts over the steps of one run (``add`` each step's ``"next"``).

    Keyword Args:
        material_k: the error (K) above which a faulty reading counts for
            ``recall_material``. Defaults to :data:`MATERIAL_K`.

    Examples:
        >>> from torchrl_hvac import pretrained
        >>> from torchrl_hvac.evaluation.detection import DetectionCounter
        >>> from torchrl_hvac.transforms import HoldAttack, make_env
        >>> env = make_env("single_zone", faults=[HoldAttack(0.05, 30)], seed=0,
        ...                period="august", keep_minutes=True,
        ...                predictor=pretrained.load("single_zone", "predictor"),
        ...                selector=pretrained.load("single_zone", "selector"))
        >>> counter = DetectionCounter()
        >>> for step in env.rollout(16)["next"]:
        ...     counter.add(step)
        >>> sorted(counter.summary())[:3]
        ['decisions', 'delay_minutes', 'detected']
    """

    def __init__(self, *, material_k: float = MATERIAL_K):
        self.material_k = float(material_k)
        self.counts = dict.fromkeys(
            ("tp", "fp", "fn", "tn", "material", "material_tp", "episodes", "found"), 0
        )
        self.delay_total = 0.0
        self._open = self._found = self._start = None
        self._minute = 0

    def add(self, step: TensorDictBase) -> None:
        """Counts one step's decisions; ``step`` is the env's ``"next"`` (any batch shape)."""
        flag = step.get(keys.PROPOSAL_USE_PREDICTED, None)
        minutes = step.get(keys.MINUTES, None)
        fault_key = keys.minute_series(keys.SENSOR_FAULT)
        if flag is None or minutes is None or step.get(fault_key, None) is None:
            return
        n = flag.shape[-1]
        fault = step.get(fault_key).reshape(-1, step.get(fault_key).shape[-2], n)
        reading = step.get(keys.minute_series(keys.SENSOR_TEMPERATURE)).reshape(fault.shape)
        truth = step.get(keys.minute_series(keys.TRUE_TEMPERATURE)).reshape(fault.shape)
        series = step.get(keys.minute_series(keys.PROPOSAL_USE_PREDICTED), None)
        count, length = fault.shape[:2]
        if series is not None:  # a decision every minute
            flags, decided = series.reshape(fault.shape), range(length)
        else:  # one decision, the step's last minute
            flags = torch.zeros_like(fault)
            flags[:, -1] = flag.reshape(count, n)
            decided = (length - 1,)
        if self._open is None:
            self._open = torch.zeros(count, n, dtype=torch.bool)
            self._found = torch.zeros(count, n, dtype=torch.bool)
            self._start = torch.zeros(count, n, dtype=torch.long)
        material = (reading - truth).abs().nan_to_num(float("inf")) > self.material_k
        for t in range(length):
            faulty = fault[:, t]
            began = faulty & ~self._open
            self.counts["episodes"] += int(began.sum())
            self._start = torch.where(began, self._minute, self._start)
            self._found &= ~began
            self._open = faulty
            if t in decided:
                rejected = flags[:, t]
                self.counts["tp"] += int((faulty & rejected).sum())
                self.counts["fp"] += int((~faulty & rejected).sum())
                self.counts["fn"] += int((faulty & ~rejected).sum())
                self.counts["tn"] += int((~faulty & ~rejected).sum())
                big = faulty & material[:, t]
                self.counts["material"] += int(big.sum())
                self.counts["material_tp"] += int((big & rejected).sum())
                first = faulty & rejected & ~self._found
                self.counts["found"] += int(first.sum())
                self.delay_total += float((self._minute - self._start)[first].sum())
                self._found |= first
            self._minute += 1

    def summary(self) -> dict:
        """``precision``, ``recall``, ``recall_material``, ``detected``, ``delay_minutes``
        (see the module), and the counts they come from."""
        c = self.counts

        def ratio(num: float, den: float) -> float | None:
            return num / den if den else None

        return {
            "precision": ratio(c["tp"], c["tp"] + c["fp"]),
            "recall": ratio(c["tp"], c["tp"] + c["fn"]),
            "recall_material": ratio(c["material_tp"], c["material"]),
            "detected": ratio(c["found"], c["episodes"]),
            "delay_minutes": ratio(self.delay_total, c["found"]),
            "decisions": c["tp"] + c["fp"] + c["fn"] + c["tn"],
            **{k: c[k] for k in ("tp", "fp", "fn", "episodes")},
        }


def detection_text(detection: dict) -> str:
    """The detection metrics of a run in words (``None`` values as n/a)."""

    def pct(value):
        return "n/a" if value is None else f"{100 * value:.1f} %"

    delay = detection["delay_minutes"]
    return (
        f"detection: precision {pct(detection['precision'])}, recall {pct(detection['recall'])} "
        f"({pct(detection['recall_material'])} of the faulty readings > 0.5 K off), "
        f"{pct(detection['detected'])} of {detection['episodes']} fault episodes caught"
        + ("" if delay is None else f", after {delay:.1f} min on average")
    )
