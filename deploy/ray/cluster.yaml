# A Ray cluster of your own machines for pushwatch campaigns (Ray's cluster launcher, on-premise
# provider): `ray up deploy/ray/cluster.yaml` from the repository's root installs this very tree
# on every machine and starts Ray; then `ray attach deploy/ray/cluster.yaml` and, on the head,
# `~/pw/bin/pushwatch sweep paper_static --seeds 100 --ray auto`. `ray down` stops it.
# Put your hosts below. Every machine needs Python 3.11 (python3.11 on PATH, with venv) and SSH
# access for ssh_user; `ray up` ships this machine's Ray token (~/.ray/auth_token, or the file
# RAY_AUTH_TOKEN_PATH names: make one with `ray get-auth-token --generate`) to the head, which
# hands it to the workers. Checked against Ray's config schema by tests/cluster; not run here.
cluster_name: pushwatch

provider:
  type: local
  head_ip: head.example.org
  worker_ips: [node1.example.org, node2.example.org]

auth:
  ssh_user: pushwatch
  # ssh_private_key: ~/.ssh/id_ed25519

max_workers: 2  # the on-premise provider: the number of worker_ips
upscaling_speed: 1.0
idle_timeout_minutes: 5

# The same pushwatch on every node: this tree, installed in a venv of its own. A run refuses
# to start on a node whose sources or libraries differ from the driver's.
file_mounts:
  ~/pushwatch-src: .
rsync_exclude: [".venv", ".git", "runs", "**/__pycache__"]

setup_commands:
  - python3.11 -m venv ~/pw && ~/pw/bin/pip install --quiet -e "$HOME/pushwatch-src[cluster]"

head_start_ray_commands:
  - ~/pw/bin/ray stop
  - ~/pw/bin/ray start --head --port=6379 --disable-usage-stats --autoscaling-config=~/ray_bootstrap_config.yaml

worker_start_ray_commands:
  - ~/pw/bin/ray stop
  - ~/pw/bin/ray start --address=$RAY_HEAD_IP:6379 --disable-usage-stats
