"""What a local Ray cluster exposes is what docs/guides/ray-cluster.md says: its servers listen
on every interface (not loopback only), and token authentication is on."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

try:
    import ray  # noqa: F401

    HAVE_RAY = True
except ImportError:
    HAVE_RAY = False

GUIDE = Path(__file__).parents[2] / "docs" / "guides" / "ray-cluster.md"
PROBE = r"""
import json, os, ray
ray.init(address="local", num_cpus=1, include_dashboard=False, log_to_driver=False)
inodes = set()
for pid in filter(str.isdigit, os.listdir("/proc")):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            cmd = f.read().decode(errors="replace")
        if "gcs_server" not in cmd and "raylet" not in cmd:
            continue
        if os.environ["RAY_TMPDIR"] not in cmd:  # another cluster of this machine
            continue
        for fd in os.listdir(f"/proc/{pid}/fd"):
            target = os.readlink(f"/proc/{pid}/fd/{fd}")
            if target.startswith("socket:["):
                inodes.add(target[8:-1])
    except OSError:
        continue
listening = []
for table, width in (("/proc/net/tcp", 8), ("/proc/net/tcp6", 32)):
    with open(table) as f:
        for line in f.readlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # 0A: LISTEN
                host = fields[1].split(":")[0]
                listening.append("any" if set(host) == {"0"} else host)
ray.shutdown()
print(json.dumps(listening))
"""


@pytest.mark.skipif(
    not HAVE_RAY or not Path("/proc/net/tcp").exists(),
    reason='needs the ray extra (pip install -e ".[ray]") and Linux\'s /proc',
)
def test_a_local_cluster_listens_on_every_interface_with_a_token(tmp_path):
    short = tempfile.mkdtemp(prefix="ray-", dir="/tmp")  # Ray's socket paths: < 108 bytes
    env = {**os.environ, "HOME": str(tmp_path), "RAY_TMPDIR": short}
    env.pop("RAY_ADDRESS", None)
    try:
        done = subprocess.run(
            [sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, timeout=180
        )
    finally:
        shutil.rmtree(short, ignore_errors=True)
    assert done.returncode == 0, done.stderr[-2000:]
    listening = json.loads(done.stdout.strip().splitlines()[-1])
    assert listening, "no listening socket of the GCS server or the raylet was found"
    assert "any" in listening, listening  # 0.0.0.0 or ::, every interface: not loopback only
    assert (tmp_path / ".ray" / "auth_token").is_file()  # Ray wrote the cluster's token
    guide = GUIDE.read_text()
    assert "listens on every network interface" in guide and "loopback only" not in guide
