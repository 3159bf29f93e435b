# Sourced by the project's scripts: makes the cached PyTorch 2.13.0 visible to tch's build
# (LIBTORCH_USE_PYTORCH=1 plus the venv's python first on PATH). Installs it first if needed.
# Binaries need none of this at run time: their rpath names libtorch's folder. Also installs
# the Debian packages the build needs (setup-system.sh: OpenSSL's headers).
"$(dirname "${BASH_SOURCE[0]}")/setup-system.sh" || return 1
_gsg_py="$("$(dirname "${BASH_SOURCE[0]}")/setup-torch.sh")" || return 1
export VIRTUAL_ENV="$(dirname "$(dirname "$_gsg_py")")"
export PATH="$VIRTUAL_ENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1
unset _gsg_py
