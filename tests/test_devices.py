"""One JAX CPU device per core: the device count's setting and how a population is split."""

import subprocess
import sys
from pathlib import Path

import jax
import pytest

from autorl_nav.train.devices import ENV_VAR, population_sharding, use_cpu_cores

ROOT = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("value", ["two", "0", "-1"])
def test_a_bad_device_count_is_refused_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv(ENV_VAR, value)
    with pytest.raises(ValueError, match=ENV_VAR):
        use_cpu_cores()


def test_once_jax_has_started_the_devices_it_has_stay():
    jax.numpy.zeros(1).block_until_ready()
    with pytest.warns(UserWarning, match="JAX started before"):
        assert use_cpu_cores(5) == len(jax.devices("cpu")) == 2  # conftest asked for two before JAX started


def test_importing_the_package_and_benches_starts_no_jax_backend():
    code = ("import importlib, pkgutil, sys, jax, autorl_nav\n"
            "for m in pkgutil.walk_packages(autorl_nav.__path__, 'autorl_nav.'):\n"
            "    if 'ros' not in m.name: importlib.import_module(m.name)\n"
            "sys.path[:0] = ['bench', 'bench/experiments']\n"
            "for b in ('time_to_success', 'train_throughput', 'population_sweep'): importlib.import_module(b)\n"
            "from autorl_nav.train.devices import use_cpu_cores\n"
            "print(use_cpu_cores(3), len(jax.devices()))\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["3", "3"]  # a module-level jnp array would have started JAX with one device


def test_a_population_is_split_over_the_devices_that_divide_it():
    assert population_sharding(1) is None and population_sharding(3) is None
    assert len(population_sharding(4).device_set) == 2
    assert population_sharding(6).shard_shape((6, 5)) == (3, 5)


def test_the_cli_refuses_a_bad_device_count_with_exit_2(monkeypatch, capsys):
    from autorl_nav.cli import main

    monkeypatch.setenv(ENV_VAR, "many")
    assert main(["maps"]) == 2
    assert ENV_VAR in capsys.readouterr().err
