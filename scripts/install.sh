#!/usr/bin/env bash
# Set up cmt in the current Python environment.
#
#   bash scripts/install.sh            # cmt + simulators + test tools
#   CMT_EXTRAS=sim bash scripts/install.sh
#
# torch is installed first so that pip never pulls a multi-GB CUDA build onto a machine
# without a GPU: an existing torch is kept; with an NVIDIA driver present the default
# (CUDA) build is installed; otherwise the CPU build, from PyTorch's CPU index when that
# index is reachable, else torch==$CMT_TORCH_VERSION from the configured package index.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
EXTRAS=${CMT_EXTRAS:-sim,dev}
TORCH_VERSION=${CMT_TORCH_VERSION:-2.13.0}
CPU_INDEX=${CMT_TORCH_CPU_INDEX:-https://download.pytorch.org/whl/cpu}

if "$PY" -c "import torch" 2>/dev/null; then
  echo "cmt: keeping installed torch $("$PY" -c 'import torch; print(torch.__version__)')"
elif command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then
  echo "cmt: NVIDIA GPU found, installing torch==$TORCH_VERSION (CUDA build)"
  "$PY" -m pip install "torch==$TORCH_VERSION"
elif timeout 10 "$PY" - "$CPU_INDEX" <<'PYEOF' 2>/dev/null
import sys, urllib.request
urllib.request.urlopen(sys.argv[1] + "/torch/", timeout=5)
PYEOF
then
  echo "cmt: no GPU, installing the CPU build of torch==$TORCH_VERSION from $CPU_INDEX"
  "$PY" -m pip install "torch==$TORCH_VERSION" --index-url "$CPU_INDEX" --extra-index-url https://pypi.org/simple
else
  echo "cmt: no GPU and no CPU index reachable, installing torch==$TORCH_VERSION from the configured index"
  "$PY" -m pip install "torch==$TORCH_VERSION"
fi

"$PY" -m pip install -e ".[$EXTRAS]"
"$PY" -m pip install -e examples/hand_plugin --no-deps
echo "cmt: installed; try 'cmt hands' and 'python -m pytest'"
