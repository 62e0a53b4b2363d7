"""The Ray executor on a local Ray instance: the same bits as the local executor."""

import json

import numpy as np
import pytest
import ray

from papilio import cli
from papilio.config import schema as config
from papilio.experiments import evaluation


@pytest.fixture(scope="module")
def local_ray(tmp_path_factory):
    temp = tmp_path_factory.mktemp("ray")
    ray.init(num_cpus=2, include_dashboard=False, _temp_dir=str(temp), log_to_driver=False,
             configure_logging=False)
    yield
    ray.shutdown()


def test_generation_on_ray_matches_local(local_ray, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[flight]\nduration_s = 0.1\n")
    toml = config.dumps(config.load(path))
    weights = np.random.default_rng(4).uniform(-1, 1, (5, 25))
    local = evaluation.LocalExecutor(1).evaluate(toml, weights, "literal")
    remote = evaluation.RayExecutor(tasks=3).evaluate(toml, weights, "literal")
    np.testing.assert_array_equal(remote.fitness, local.fitness)
    np.testing.assert_array_equal(remote.final_x_m, local.final_x_m)
    assert remote.terminated == local.terminated


def test_optimize_on_ray_matches_local(local_ray, tmp_path):
    path = tmp_path / "c.toml"
    path.write_text("[flight]\nduration_s = 0.1\n[search]\nparticles = 4\niterations = 3\n")
    for executor in ("local", "ray"):
        assert cli.main(["optimize", "--config", str(path), "--out", str(tmp_path / executor),
                         "--executor", executor, "--quiet"]) == 0
    assert ((tmp_path / "ray" / "generations.jsonl").read_text()
            == (tmp_path / "local" / "generations.jsonl").read_text())
    local = json.loads((tmp_path / "local" / "summary.json").read_text())
    remote = json.loads((tmp_path / "ray" / "summary.json").read_text())
    assert remote["final_best_H"] == local["final_best_H"]
