#!/usr/bin/python3
"""An independent reader of the brick store, written from ingest/FORMAT.md alone.

Usage: independent_reader.py STORE.brk SOURCE.nii[.gz] [CODEC]
Validates the preamble, trailer and header checksum, decodes every brick, reassembles every
level from brick interiors, and checks level 0 against the source NIfTI (read by nibabel) and
each coarser level against the format's downsampling rule (numpy). Exits non-zero on any
mismatch. With CODEC (a codec number of the index), also fails unless some brick uses it.
"""
import json
import struct
import sys

import blosc
import lz4.block
import nibabel
import numpy as np
import xxhash
import zstandard

DTYPES = {"uint8": np.uint8, "uint16": np.uint16, "int16": np.int16, "float32": np.float32}


def fail(msg):
    print(f"independent_reader: {msg}", file=sys.stderr)
    sys.exit(1)


def morton_decode(code):
    c = [0, 0, 0]
    for n in range(21):
        for a in range(3):
            c[a] |= ((code >> (3 * n + a)) & 1) << n
    return c


def read_store(path):
    data = open(path, "rb").read()
    magic, vmaj, vmin, moff, msize, ioff, isize, fsize, csum = struct.unpack_from("<8sIIQQQQQQ", data, 0)
    if magic != b"BRICKRAY" or vmaj != 1:
        fail("bad magic or version")
    if fsize != len(data):
        fail("file size mismatch")
    tmagic, tsum = struct.unpack_from("<8sQ", data, fsize - 16)
    if tmagic != b"BRKEND\0\0" or tsum != csum:
        fail("bad trailer")
    h = xxhash.xxh3_64()
    h.update(data[:56])
    h.update(data[moff:moff + msize])
    h.update(data[ioff:ioff + isize])
    if h.intdigest() != csum:
        fail("header checksum mismatch")
    meta = json.loads(data[moff:moff + msize].decode())
    return data, meta


def level_arrays(data, meta):
    B = meta["brick_edge"]
    E = B + 2
    dt = np.dtype(DTYPES[meta["dtype"]]).newbyteorder("<")
    levels = []
    prev_end = None
    codecs = {}
    for l in range(len(meta["levels"]) - 1, -1, -1):
        lm = meta["levels"][l]
        dims = lm["dims"]
        expect = [-(-d // (1 << l)) for d in meta["dims"]]
        if dims != expect or lm["bricks"] != [-(-d // B) for d in dims]:
            fail(f"level {l} dims disagree with the formula")
        vol = np.full((dims[2], dims[1], dims[0]), meta["background"], dtype=dt)
        last_morton = -1
        for r in range(lm["record_count"]):
            off = lm["index_offset"] + 64 * r
            morton, boff, size, flags, codec, _, mn, mx, smn, smx, bsum = struct.unpack_from("<QQIBBHddddQ", data, off)
            if morton <= last_morton:
                fail(f"level {l} not in Morton order")
            last_morton = morton
            i, j, k = morton_decode(morton)
            if flags == 2:
                brick = np.full((E, E, E), mn, dtype=dt)
            elif flags == 1:
                if prev_end is not None and boff != prev_end:
                    fail(f"level {l} brick data not contiguous")
                prev_end = boff + size
                raw = data[boff:boff + size]
                if xxhash.xxh3_64_intdigest(raw) != bsum:
                    fail(f"brick ({l},{i},{j},{k}) checksum mismatch")
                n = E * E * E * dt.itemsize
                codecs[codec] = codecs.get(codec, 0) + 1
                if codec == 1:
                    raw = lz4.block.decompress(raw, uncompressed_size=n)
                elif codec == 2:
                    raw = zstandard.ZstdDecompressor().decompress(raw, max_output_size=n)
                elif codec == 3:
                    raw = blosc.decompress(raw)
                elif codec != 0:
                    fail(f"brick ({l},{i},{j},{k}) has unknown codec {codec}")
                if len(raw) != n:
                    fail(f"brick ({l},{i},{j},{k}) decodes to {len(raw)} bytes, not {n}")
                brick = np.frombuffer(raw, dtype=dt).reshape(E, E, E)
            else:
                fail("bad flags")
            if brick.min() != mn or brick.max() != mx:
                fail(f"brick ({l},{i},{j},{k}) min/max disagree with the index")
            # Apron check: voxel (a,b,c) is level voxel clamp(B*i-1+a, ...).
            x0, y0, z0 = B * i, B * j, B * k
            x1, y1, z1 = min(x0 + B, dims[0]), min(y0 + B, dims[1]), min(z0 + B, dims[2])
            vol[z0:z1, y0:y1, x0:x1] = brick[1:1 + z1 - z0, 1:1 + y1 - y0, 1:1 + x1 - x0]
            levels.append(("apron", (l, i, j, k, brick)))
        levels.append(("level", l, vol))
    meta["_codecs"] = codecs
    return levels


def check_aprons(meta, vols, aprons):
    B = meta["brick_edge"]
    E = B + 2
    for (l, i, j, k, brick) in aprons:
        v = vols[l]
        dz, dy, dx = v.shape
        zi = np.clip(np.arange(E) + B * k - 1, 0, dz - 1)
        yi = np.clip(np.arange(E) + B * j - 1, 0, dy - 1)
        xi = np.clip(np.arange(E) + B * i - 1, 0, dx - 1)
        if not np.array_equal(v[np.ix_(zi, yi, xi)], brick):
            fail(f"brick ({l},{i},{j},{k}) apron does not match its neighbours")


meta_downsample = "mean"


def downsample(v, dt):
    dz, dy, dx = v.shape
    pz, py, px = -(-dz // 2), -(-dy // 2), -(-dx // 2)
    z = np.minimum(np.arange(2 * pz), dz - 1)
    y = np.minimum(np.arange(2 * py), dy - 1)
    x = np.minimum(np.arange(2 * px), dx - 1)
    e = v[np.ix_(z, y, x)].astype(np.float64 if dt == np.float32 else np.int64)
    s = e.reshape(pz, 2, py, 2, px, 2).sum(axis=(1, 3, 5))
    if dt == np.float32:
        return (s / 8).astype(np.float32)
    if meta_downsample != "mean":
        fail(f"this reader checks only mean downsampling, not {meta_downsample}")
    return ((2 * s + 8) // 16).astype(dt)


def main():
    store, source = sys.argv[1], sys.argv[2]
    want_codec = int(sys.argv[3]) if len(sys.argv) > 3 else None
    global meta_downsample
    data, meta = read_store(store)
    meta_downsample = meta["downsample"]
    items = level_arrays(data, meta)
    if want_codec is not None and meta["_codecs"].get(want_codec, 0) == 0:
        fail(f"no brick uses codec {want_codec} (codecs used: {meta['_codecs']})")
    vols = {}
    aprons = []
    for it in items:
        if it[0] == "level":
            vols[it[1]] = it[2]
        else:
            aprons.append(it[1])
    check_aprons(meta, vols, aprons)
    src = np.asanyarray(nibabel.load(source).dataobj)
    src = np.transpose(src, (2, 1, 0))  # nibabel is x-slowest in index order; ours is (z, y, x)
    if not np.array_equal(vols[0], src.astype(vols[0].dtype)):
        fail("level 0 differs from the source")
    if not np.allclose(np.array(meta["affine"]).reshape(4, 4), nibabel.load(source).affine, atol=1e-4):
        fail("affine differs from the source")
    for l in range(1, len(meta["levels"])):
        if not np.array_equal(vols[l], downsample(vols[l - 1], vols[l].dtype.type)):
            fail(f"level {l} is not the documented downsampling of level {l - 1}")
    hist = np.array(meta["histogram"]["counts"])
    if hist.sum() != src.size:
        fail("histogram does not count every voxel")
    print(f"independent_reader: OK: {len(meta['levels'])} levels, {len(aprons)} bricks checked, "
          f"stored bricks by codec {meta['_codecs']}")


if __name__ == "__main__":
    main()
