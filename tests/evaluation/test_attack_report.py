"""The attack table from cell records: the claim is judged on the attacked zone."""

import pytest

from torchrl_hvac.evaluation.attacks import (
    ATTACK_CONTROLLERS,
    build_attack_table,
    check_attack_claims,
    reproduce_attacks,
    write_attack_report,
)
from torchrl_hvac.evaluation.sweep import ATTACK_TABLES, grid


def _records(ftf_hold_theta):
    records = {}
    for cell in grid(("single_zone", "four_zone"), tuple(ATTACK_TABLES), ATTACK_CONTROLLERS):
        n = 1 if cell.preset == "single_zone" else 4
        theta = [0.1] * n
        if cell.controller == "ftf" and cell.table == "hold" and not cell.clean:
            theta = [ftf_hold_theta] + [0.1] * (n - 1)  # the attacked zone only
        detection = None
        if cell.controller != "dqn" and not cell.clean:
            detection = dict.fromkeys(("precision", "recall", "recall_material", "detected"), 0.5)
            detection["delay_minutes"] = 2.0
        result = {"theta": theta, "theta_std": [0.0] * n, "theta_mean": sum(theta) / n}
        result.update(cost=100.0, detection=detection)
        records[cell.name] = {"result": result}
    return records


def test_the_claim_fails_when_the_attacked_zone_leaves_the_band_more_than_a_point_more():
    tables = build_attack_table(_records(ftf_hold_theta=1.5))
    claims = {claim: holds for claim, holds, _ in check_attack_claims(tables)}
    hold = "four_zone, hold attack: FTF's θ (attacked zone) within 1 pp of its fault-free θ"
    assert claims[hold] is False
    assert claims[hold.replace("hold", "ramp")] is True
    assert tables["four_zone"]["ftf"]["hold"]["theta_attacked"] == 1.5


def test_the_report_shows_every_attack_and_the_detection_rows(tmp_path):
    tables = build_attack_table(_records(ftf_hold_theta=0.5))
    results = {
        "command": "torchrl-hvac reproduce --table attacks",
        "seeds": [0],
        "replicas": 3,
        "period": "08-01 + 31 days",
        "wall_time_s": 60.0,
        "cells": 30,
        "versions": {"torch": "x"},
        "backend": "rc",
        "tables": tables,
    }
    text = write_attack_report(tmp_path, results).read_text()
    assert "| controller | | none | hold | ramp | replay | adversarial |" in text
    assert "| FTF | minutes to first rejection | – | 2.0 | 2.0 | 2.0 | 2.0 |" in text
    assert "| DQN + Hampel | recall (%) | – | 50.0 |" in text


def test_missing_models_name_the_file_and_the_command_that_trains_them(tmp_path):
    with pytest.raises(ValueError, match="reproduce --table faults"):
        reproduce_attacks(tmp_path, models=tmp_path, progress=False)
