"""The batch engine (issue 24): jobs files, serial runs, and Ray tasks on a local cluster
the test starts on loopback (`ray start --head`, stopped at the end)."""

import json
import os
import secrets
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from aeroinspect.errors import InputError
from aeroinspect.evaluation.batch import TIMING, Job, execute, load_jobs

TUM = "tum_rgbd_snippets/fr2_desk_10hz_20f"
KITTI = "kitti_odom_snippets/KITTI_sequence_1"


def _jobs_file(folder: Path, text: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "jobs.yaml"
    path.write_text(text)
    return path


def test_a_jobs_file_expands_to_every_run(shared_data: Path, tmp_path: Path) -> None:
    path = _jobs_file(
        tmp_path,
        f"sequences:\n  - {shared_data / KITTI}\n  - {{path: {shared_data / TUM}, label: desk}}\n"
        "frontends: [orb, afe]\nruns: 2\nseed: 5\nmodes: [stereo, mono]\n",
    )
    jobs = load_jobs(path)
    assert len(jobs) == 2 * 2 * 2 * 2
    assert jobs[0] == Job(str((shared_data / KITTI).resolve()), "orb", 5, "stereo",
                          "KITTI_sequence_1/stereo", None, 0)  # fmt: skip
    assert {j.label for j in jobs} >= {"desk/mono", "desk/stereo"}
    assert sorted({j.seed for j in jobs}) == [5, 6]


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("sequences: [nowhere]\nfrontends: [orb]\n", "sequence nowhere: no such folder"),
        ("sequences: [.]\nfrontends: [sift]\n", "unknown front end(s) sift"),
        ("sequences: [.]\nfrontends: [orb]\nseeds: [a]\n", "seeds must be whole numbers"),
        ("sequences: [.]\nfrontends: [orb]\nmodes: [both]\n", "modes are auto, stereo, mono"),
        ("sequences: [.]\nfrontend: [orb]\n", "unknown key(s) frontend"),
        ("sequences: []\nfrontends: [orb]\n", "sequences must be a non-empty list"),
    ],
)
def test_a_bad_jobs_file_is_one_line(tmp_path: Path, text: str, message: str) -> None:
    path = _jobs_file(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_jobs(path)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)


def test_a_run_that_raises_is_a_failed_outcome_not_a_lost_one() -> None:
    outcomes = execute(int, ["12", "twelve", "7"], threads=1)
    assert [o.value for o in outcomes] == [12, None, 7]
    assert outcomes[1].error.startswith("ValueError: invalid literal for int()")


def test_the_batch_command_keeps_a_failed_row(run, shared_data: Path, tmp_path: Path) -> None:
    bogus = tmp_path / "net.pt"
    bogus.write_bytes(b"not a network")
    path = _jobs_file(tmp_path, f"sequences: [{shared_data / KITTI}]\nfrontends: [orb, learned]\n"
                                f"keypoint_model: {bogus}\n")  # fmt: skip
    result = run("eval", "batch", path, "--json", tmp_path / "out.json")
    assert result.code == 1 and "1 of 2 runs failed" in result.out
    rows = json.loads((tmp_path / "out.json").read_text())["runs"]
    assert [r["method"] for r in rows] == ["orb", "learned"]
    assert rows[0]["error"] is None and rows[0]["rmse"] < 0.1 and rows[0]["tracked"] == 51
    assert f"{bogus}: not a keypoint checkpoint" in rows[1]["error"] and rows[1]["rmse"] is None
    bad = run("eval", "batch", tmp_path / "none.yaml")
    assert bad.code == 2 and "none.yaml: no such file" in bad.err


@pytest.fixture(scope="module")
def ray_cluster():
    """A Ray head node of 2 CPUs on 127.0.0.1 (a failure under CI when Ray is missing:
    `make test` installs the scale extra)."""
    ray_cli = Path(sys.executable).with_name("ray")
    if not ray_cli.is_file():
        if os.environ.get("CI"):
            pytest.fail("Ray is not installed; make test installs '.[dev,scale]'")
        pytest.skip("Ray is not installed (pip install -e '.[scale]')")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    # Ray's clusters ask for a token by default (RAY_AUTH_MODE=token): the head and this
    # process, its client, share one made for the test
    before = os.environ.get("RAY_AUTH_TOKEN")
    os.environ["RAY_AUTH_TOKEN"] = before or secrets.token_hex(32)
    try:
        yield from _head(ray_cli, port)
    finally:
        if before is None:
            os.environ.pop("RAY_AUTH_TOKEN", None)


def _head(ray_cli: Path, port: int):
    env = dict(os.environ, RAY_USAGE_STATS_ENABLED="0")
    head = subprocess.Popen(
        [str(ray_cli), "start", "--head", "--node-ip-address", "127.0.0.1", "--port",
         str(port), "--num-cpus", "2", "--include-dashboard", "false",
         "--disable-usage-stats", "--block"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env,
    )  # fmt: skip
    try:
        lines = []
        for line in head.stdout:
            lines.append(line)
            if "will now block" in line:
                break
        else:
            pytest.fail("ray start failed:\n" + "".join(lines[-20:]))
        yield f"127.0.0.1:{port}"
    finally:
        head.terminate()
        try:
            head.wait(60)
        except subprocess.TimeoutExpired:
            head.kill()


@pytest.mark.slow
def test_the_batch_on_ray_gives_the_serial_table(
    run, ray_cluster: str, shared_data: Path, tmp_path: Path
) -> None:
    path = _jobs_file(tmp_path, f"sequences: [{shared_data / TUM}, {shared_data / KITTI}]\n"
                                "frontends: [orb, afe]\n")  # fmt: skip
    serial = run("eval", "batch", path, "--json", tmp_path / "serial.json")
    assert serial.code == 0, serial.err
    on_ray = run("eval", "batch", path, "--ray", ray_cluster, "--json", tmp_path / "ray.json")
    assert on_ray.code == 0, on_ray.err
    a = json.loads((tmp_path / "serial.json").read_text())
    b = json.loads((tmp_path / "ray.json").read_text())
    assert (a["engine"], b["engine"]) == ("serial", "ray")
    assert len(a["runs"]) == len(b["runs"]) == 4
    for x, y in zip(a["runs"], b["runs"], strict=True):
        assert {k: v for k, v in x.items() if k not in TIMING} == {
            k: v for k, v in y.items() if k not in TIMING}  # fmt: skip
    table = [line for line in serial.out.splitlines() if line.startswith("| ")]
    assert table == [line for line in on_ray.out.splitlines() if line.startswith("| ")]
    assert len(table) == 5 and table[0] == "| sequence | orb | afe |"


@pytest.mark.slow
def test_on_ray_a_task_that_raises_or_dies_is_a_failed_row(ray_cluster: str) -> None:
    outcomes = execute(int, ["3", "three"], ray=ray_cluster)
    assert outcomes[0].value == 3 and outcomes[0].error is None
    assert outcomes[1].error.startswith("ValueError: invalid literal for int()")
    dead = execute(os._exit, [3], ray=ray_cluster, retries=0)  # the worker process dies
    assert dead[0].value is None and "Error" in dead[0].error
