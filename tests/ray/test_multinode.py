"""Two Ray nodes on 127.0.0.1 (one CPU each): RLlib env runners and sweep trials run on both
(Ray's actor table says so), and a sweep survives losing the second node."""

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

from conftest import TINY_RLLIB, TINY_SB3, cli, popen, stop  # noqa: E402

#: fast detection of a lost node (default: about 30 s)
SYSTEM_CONFIG = {"health_check_initial_delay_ms": 0, "health_check_period_ms": 500,
                 "health_check_failure_threshold": 3}
TRIAL_CLASS = "ImplicitFunc"  # Ray Tune's actor class of a function trainable


def _actors(cluster, cls=None):
    rows = cluster.global_state.actor_table(None, None, None).values()
    return [a for a in rows if cls is None or a["ActorClassName"] == cls]


@pytest.mark.multinode
def test_two_node_cluster_rllib_and_sweep_survive_node_loss(tmp_path):
    from ray._private.utils import get_ray_address_file
    from ray.cluster_utils import Cluster

    temp = tempfile.mkdtemp(prefix="cpr-", dir="/tmp")  # short: Ray's socket paths are limited
    # Cluster writes its address file into Ray's default temp dir whatever temp_dir says, and fails
    # on a machine where no Ray has made that dir yet
    os.makedirs(os.path.dirname(get_ray_address_file(None)), exist_ok=True)
    cluster = Cluster(initialize_head=True, shutdown_at_exit=True, head_node_args=dict(
        num_cpus=1, node_ip_address="127.0.0.1", include_dashboard=False, temp_dir=temp,
        _system_config=SYSTEM_CONFIG))
    # Cluster records its address in Ray's default temp dir ("ray_current_cluster"), where any
    # ray.init() on this machine would find and join it: remove the record
    from ray._common.utils import reset_ray_address

    reset_ray_address()
    sweep = None
    try:
        second = cluster.add_node(num_cpus=1, node_ip_address="127.0.0.1")
        cluster.wait_for_nodes(timeout=60)
        head_id, second_id = cluster.head_node.node_id, second.node_id
        nodes = cluster.global_state.node_table()
        assert {n["NodeManagerAddress"] for n in nodes} == {"127.0.0.1"}, nodes  # loopback only

        # RLlib PPO with two env runners: one lands on each node
        t0 = time.time()
        rc, out, err = cli(["rllib", "--address", cluster.address, "--num-env-runners", "2",
                            "--timesteps", "400", "--out", tmp_path / "rllib", *TINY_RLLIB],
                           timeout=150)
        assert rc == 0, err[-3000:]
        runners = _actors(cluster, "CoopPushEnvRunner")  # coop-push rllib's default (batched) env runner
        assert {a["Address"]["NodeID"] for a in runners} == {head_id, second_id}, runners
        meta = json.loads((tmp_path / "rllib" / "config.json").read_text())
        assert meta["timesteps_done"] >= 400 and meta["training"]["num_env_runners"] == 2
        print(f"rllib on two nodes: {time.time() - t0:.0f} s")

        # a two-trial sweep; the second node dies while a trial trains there
        t0 = time.time()
        out_dir = tmp_path / "sweep"
        sweep = popen(["sweep", "--address", cluster.address, "--methods", "shared",
                       "--presets", "pressure", "--seeds", "0", "1", "--timesteps", "3000",
                       "--out", out_dir, "--max-failures", "3", "--no-report", "--quiet",
                       "--train-args", " ".join([*TINY_SB3, "--checkpoint-freq", "500"])])
        deadline = time.time() + 120
        victim = None
        while victim is None and time.time() < deadline and sweep.poll() is None:
            on_second = [a for a in _actors(cluster, TRIAL_CLASS)
                         if a["Address"]["NodeID"] == second_id and a["State"] == "ALIVE"]
            runs = [d for d in out_dir.glob("pressure/*") if (d / "config.json").is_file()]
            if on_second and runs:
                victim = on_second[0]
            time.sleep(0.2)
        assert victim is not None, "no sweep trial ran on the second node\n" + stop(sweep)[1][-3000:]
        cluster.remove_node(second, allow_graceful=False)  # kill every process of the node
        try:
            out, err = sweep.communicate(timeout=180)
        except Exception:
            out, err = stop(sweep)
            pytest.fail("the sweep did not finish after the node loss\n" + err[-3000:])
        res_file = out_dir / "results.json"
        assert sweep.returncode == 0, (res_file.read_text() if res_file.exists() else "") + err[-6000:]
        res = json.loads(res_file.read_text())
        assert [t["status"] for t in res["trials"]] == ["finished", "finished"], res
        for t in res["trials"]:
            m = json.loads((Path(t["run_dir"]) / "config.json").read_text())
            assert m["timesteps_done"] >= 3000 and not m["interrupted"]
        trials = _actors(cluster, TRIAL_CLASS)
        nodes = {a["Address"]["NodeID"] for a in trials}
        assert nodes == {head_id, second_id}, trials
        assert len(trials) >= 3, "the lost trial was not retried"  # two trials + the retry
        print(f"sweep with node loss: {time.time() - t0:.0f} s")
    finally:
        if sweep is not None:
            stop(sweep)
        cluster.shutdown()
        shutil.rmtree(temp, ignore_errors=True)
