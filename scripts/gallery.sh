#!/bin/sh
# Regenerates docs/gallery/*.png: the final image of every demonstration scene, and a few
# intermediate frames of the progressive and ambient demonstrations. Run from anywhere;
# takes about half a minute in release on two cores. See docs/gallery.md.
set -eu

cd "$(dirname "$0")/.."
out=docs/gallery
frames=$(mktemp -d)
trap 'rm -rf "$frames"' EXIT INT TERM
mkdir -p "$out"

cargo build --release --quiet

render() {
    cargo run --release --quiet -- render "scenes/$1.gn" -o "$out/$1.png" --frames "$frames/$1"
}

for scene in uniform-flat uniform-gouraud shadows-1ray shadows-4rays colour-bleeding \
    close-surfaces visibility-on visibility-off mesh-coarse mesh-fine; do
    render "$scene"
done

# The measured Cornell box, from its OBJ and MTL, and its mesh.
cargo run --release --quiet -- render scenes/cornell-measured.gn -o "$out/cornell-measured.png" \
    --mesh "$out/cornell-measured-mesh.png"

# The furnished room (its OBJ and MTL beside its script).
cargo run --release --quiet -- render scenes/furnished-room.gn -o "$out/furnished-room.png"

# The coarse room again, meshed by the solver (without `mesh fixed`), and its mesh.
adaptive=$(mktemp -d)
sed 's/ mesh fixed$//' scenes/mesh-coarse.gn > "$adaptive/mesh-adaptive.gn"
cargo run --release --quiet -- render "$adaptive/mesh-adaptive.gn" -o "$out/mesh-adaptive.png" \
    --mesh "$out/mesh-adaptive-mesh.png"
rm -rf "$adaptive"

# Frames every 40 shots; keep a few (named by the frame rule: NAME.SHOTS.png).
for scene in progressive ambient-on ambient-off; do
    render "$scene"
done
for shots in 40 120 400; do
    cp "$frames/progressive/progressive.$shots.png" "$out/"
done
for shots in 40 120; do
    cp "$frames/ambient-on/ambient-on.$shots.png" "$out/"
    cp "$frames/ambient-off/ambient-off.$shots.png" "$out/"
done
