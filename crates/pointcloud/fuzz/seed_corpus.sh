#!/usr/bin/env bash
# Builds the libFuzzer seed corpora from the shared real point clouds (never committed):
#   fuzz/corpus/read_pcd/  small real PCD files as they are, plus crops of real clouds in every
#                          PCD encoding (ascii / binary / binary_compressed; organized with NaNs,
#                          label + rgba, normals + curvature)
#   fuzz/corpus/read_ply/  the same crops as PLY (ascii / binary_little_endian)
# Usage: crates/pointcloud/fuzz/seed_corpus.sh [DATA_DIR]   (default: <repo>/../shared/data/pointclouds)
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
data="${1:-$here/../../../../shared/data/pointclouds}"
if [[ ! -d "$data" ]]; then
    echo "seed_corpus.sh: no data folder at $data; nothing to seed" >&2
    exit 0
fi
pcd_dir="$here/corpus/read_pcd"
ply_dir="$here/corpus/read_ply"
mkdir -p "$pcd_dir" "$ply_dir"

# small real files byte-for-byte (binary_compressed xyz; ascii xyz + normals + curvature)
install -m 0644 "$data/milk.pcd" "$pcd_dir/milk.pcd"
install -m 0644 "$data/reference/milk_cartoon_leaf5mm/cluster_9.pcd" "$pcd_dir/cluster_9.pcd"
# truncated real files (the reader must reject them cleanly)
head -c 4000 "$data/mosd_test45.pcd" > "$pcd_dir/mosd_test45_truncated.pcd"
head -c 3000 "$data/reference/milk_cartoon_leaf5mm/cluster_8.pcd" > "$pcd_dir/cluster_8_truncated.pcd"

# crops of real clouds re-encoded in every format (python3 standard library only)
python3 - "$data" "$pcd_dir" "$ply_dir" <<'PY'
import math, struct, sys
from pathlib import Path

data, pcd_dir, ply_dir = Path(sys.argv[1]), Path(sys.argv[2]), Path(sys.argv[3])

def lzf_decompress(src: bytes, size: int) -> bytes:
    out, i = bytearray(), 0
    while i < len(src):
        c = src[i]; i += 1
        if c < 32:
            out += src[i:i + c + 1]; i += c + 1
        else:
            n = c >> 5
            if n == 7:
                n += src[i]; i += 1
            ref = len(out) - ((c & 31) << 8) - src[i] - 1; i += 1
            for _ in range(n + 2):
                out.append(out[ref]); ref += 1
    assert len(out) == size
    return bytes(out)

def lzf_literal(raw: bytes) -> bytes:
    """Valid LZF made of literal runs only (<= 32 bytes each)."""
    out = bytearray()
    for k in range(0, len(raw), 32):
        chunk = raw[k:k + 32]
        out.append(len(chunk) - 1); out += chunk
    return bytes(out)

def read_pcd(path: Path):
    b = path.read_bytes()
    hdr, pos = {}, 0
    while True:
        end = b.index(b"\n", pos)
        line = b[pos:end].decode().strip(); pos = end + 1
        if not line or line.startswith("#"):
            continue
        k, *v = line.split()
        hdr[k] = v
        if k == "DATA":
            break
    fields, types, sizes = hdr["FIELDS"], hdr["TYPE"], [int(s) for s in hdr["SIZE"]]
    w, h = int(hdr["WIDTH"][0]), int(hdr["HEIGHT"][0])
    n = w * h
    fmt = {("F", 4): "f", ("U", 4): "I", ("I", 4): "i"}
    cols = {}
    kind = hdr["DATA"][0]
    if kind == "ascii":
        rows = [l.split() for l in b[pos:].decode().splitlines() if l.strip()][:n]
        for j, f in enumerate(fields):
            conv = float if types[j] == "F" else int
            cols[f] = [conv(r[j]) for r in rows]
    else:
        assert kind == "binary_compressed"
        csize, usize = struct.unpack_from("<II", b, pos)
        raw = lzf_decompress(b[pos + 8:pos + 8 + csize], usize)
        off = 0
        for j, f in enumerate(fields):
            c = fmt[(types[j], sizes[j])]
            cols[f] = list(struct.unpack_from(f"<{n}{c}", raw, off)); off += 4 * n
    return fields, types, w, h, cols

def pcd_bytes(fields, types, w, h, cols, kind: str) -> bytes:
    n = w * h
    hdr = ("# .PCD v0.7 - Point Cloud Data file format\nVERSION 0.7\n"
           f"FIELDS {' '.join(fields)}\nSIZE {' '.join('4' for _ in fields)}\n"
           f"TYPE {' '.join(types)}\nCOUNT {' '.join('1' for _ in fields)}\n"
           f"WIDTH {w}\nHEIGHT {h}\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {n}\nDATA {kind}\n").encode()
    codes = ["f" if t == "F" else ("I" if t == "U" else "i") for t in types]
    if kind == "ascii":
        def fmt(v, t):
            return ("nan" if math.isnan(v) else repr(float(v))) if t == "F" else str(v)
        body = "".join(" ".join(fmt(cols[f][i], t) for f, t in zip(fields, types)) + "\n" for i in range(n))
        return hdr + body.encode()
    if kind == "binary":
        return hdr + b"".join(struct.pack("<" + "".join(codes), *(cols[f][i] for f in fields)) for i in range(n))
    raw = b"".join(struct.pack(f"<{n}{c}", *cols[f]) for f, c in zip(fields, codes))
    comp = lzf_literal(raw)
    return hdr + struct.pack("<II", len(comp), len(raw)) + comp

def ply_bytes(fields, w, h, cols, binary: bool) -> bytes:
    n = w * h
    props = [("float", "x"), ("float", "y"), ("float", "z")]
    get = [lambda i, a=a: cols[a][i] for a in "xyz"]
    if "normal_x" in cols:
        props += [("float", "nx"), ("float", "ny"), ("float", "nz")]
        get += [lambda i, a=a: cols[a][i] for a in ("normal_x", "normal_y", "normal_z")]
    if "rgba" in cols:
        props += [("uchar", "red"), ("uchar", "green"), ("uchar", "blue")]
        get += [lambda i, s=s: (cols["rgba"][i] >> s) & 255 for s in (16, 8, 0)]
    if "curvature" in cols:
        props += [("float", "curvature")]; get += [lambda i: cols["curvature"][i]]
    if "label" in cols:
        props += [("uint", "label")]; get += [lambda i: cols["label"][i]]
    hdr = (f"ply\nformat {'binary_little_endian' if binary else 'ascii'} 1.0\ncomment crop of a real cloud\n"
           f"element vertex {n}\n" + "".join(f"property {t} {p}\n" for t, p in props) +
           "element face 1\nproperty list uchar int vertex_indices\nend_header\n").encode()
    code = "".join({"float": "f", "uchar": "B", "uint": "I"}[t] for t, _ in props)
    if binary:
        body = b"".join(struct.pack("<" + code, *(g(i) for g in get)) for i in range(n))
        return hdr + body + struct.pack("<Biii", 3, 0, 1, 2)
    body = "".join(" ".join(str(g(i)) for g in get) + "\n" for i in range(n))
    return hdr + (body + "3 0 1 2\n").encode()

def crop(src, x0, y0, cw, ch):
    fields, types, w, h, cols = src
    idx = [(y0 + r) * w + x0 + c for r in range(ch) for c in range(cw)]
    return fields, types, cw, ch, {f: [cols[f][i] for i in idx] for f in fields}

def head(src, k):
    fields, types, w, h, cols = src
    k = min(k, w * h)
    return fields, types, k, 1, {f: v[:k] for f, v in cols.items()}

clouds = {
    # organized 640x480 label x y z rgba: a 24x16 window on the table edge (NaN pixels included)
    "mosd45_crop": crop(read_pcd(data / "mosd_test45.pcd"), 300, 100, 24, 16),
    # organized x y z rgba
    "milk_scene_crop": crop(read_pcd(data / "milk_cartoon_all_small_clorox.pcd"), 200, 240, 20, 12),
    # unorganized x y z normal_x normal_y normal_z curvature
    "cluster_8_head": head(read_pcd(data / "reference" / "milk_cartoon_leaf5mm" / "cluster_8.pcd"), 200),
    "milk_head": head(read_pcd(data / "milk.pcd"), 300),
}
for name, c in clouds.items():
    fields, types, w, h, cols = c
    for kind in ("ascii", "binary", "binary_compressed"):
        (pcd_dir / f"{name}_{kind}.pcd").write_bytes(pcd_bytes(fields, types, w, h, cols, kind))
    (ply_dir / f"{name}_ascii.ply").write_bytes(ply_bytes(fields, w, h, cols, False))
    (ply_dir / f"{name}_binary.ply").write_bytes(ply_bytes(fields, w, h, cols, True))
PY
echo "seeded $(ls "$pcd_dir" | wc -l) PCD and $(ls "$ply_dir" | wc -l) PLY inputs under $here/corpus"
