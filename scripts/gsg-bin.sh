# Sourced by scripts that run gsg (from the repository root): GSG is $GSG if set, else this
# checkout's target/release/gsg, built first (quietly; libtorch from torch-env.sh).
GSG="${GSG:-target/release/gsg}"
if [ "$GSG" = target/release/gsg ]; then
  source scripts/torch-env.sh
  cargo build --release --locked -q -p gsg
fi
