//! Mutation fuzzing of the PCD and PLY parsers: random byte flips, insertions, deletions and
//! truncations of valid files of every encoding must give a cloud or a `FileFormat` error,
//! never a panic (a deterministic stand-in for a cargo-fuzz run; 50,000 executions).

use pointcloud::{Error, PointCloud, io_pcd, io_ply};

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn seeds() -> (Vec<Vec<u8>>, Vec<Vec<u8>>) {
    let mut c = PointCloud::from_points((0..40).map(|i| [i as f32 * 0.01, -(i as f32) * 0.02, 1.0 + i as f32 * 1e-3]).collect());
    c.rgba = Some((0..40).map(|i| 0xff00_0000 | i * 977).collect());
    c.normals = Some(vec![[0.0, 0.0, -1.0]; 40]);
    c.labels = Some((0..40).collect());
    let pcd = [io_pcd::PcdData::Ascii, io_pcd::PcdData::Binary, io_pcd::PcdData::BinaryCompressed].map(|d| io_pcd::encode_pcd(&c, d).unwrap()).to_vec();
    let ply = [io_ply::PlyFormat::Ascii, io_ply::PlyFormat::BinaryLittleEndian].map(|f| io_ply::encode_ply(&c, f).unwrap()).to_vec();
    (pcd, ply)
}

fn mutate(rng: &mut Rng, base: &[u8]) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..=rng.below(6) {
        match rng.below(5) {
            0 | 1 if !b.is_empty() => {
                let i = rng.below(b.len());
                b[i] = rng.next() as u8;
            }
            2 => {
                let i = rng.below(b.len() + 1);
                b.insert(i, [b'0', b' ', b'\n', b'9', 0xff, b'-'][rng.below(6)]);
            }
            3 if !b.is_empty() => {
                let i = rng.below(b.len());
                b.remove(i);
            }
            _ => {
                let n = rng.below(b.len() + 1);
                b.truncate(n);
            }
        }
    }
    b
}

#[test]
fn mutated_files_never_panic() {
    let (pcd, ply) = seeds();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let (mut ok, mut err) = (0usize, 0usize);
    for _ in 0..10_000 {
        for base in &pcd {
            match io_pcd::parse_pcd(&mutate(&mut rng, base), "fuzz.pcd") {
                Ok(c) => {
                    assert_eq!(c.points.len(), c.width * c.height);
                    ok += 1;
                }
                Err(Error::FileFormat { path, .. }) => {
                    assert_eq!(path, "fuzz.pcd");
                    err += 1;
                }
                Err(e) => panic!("unexpected error kind: {e}"),
            }
        }
        for base in &ply {
            match io_ply::parse_ply(&mutate(&mut rng, base), "fuzz.ply") {
                Ok(_) => ok += 1,
                Err(Error::FileFormat { .. }) => err += 1,
                Err(e) => panic!("unexpected error kind: {e}"),
            }
        }
    }
    assert_eq!(ok + err, 50_000);
    assert!(err > 10_000 && ok > 1_000, "ok {ok}, err {err}");
}

#[test]
fn lying_sizes_fail_before_allocating() {
    let (pcd, _) = seeds();
    for base in &pcd {
        let text = String::from_utf8_lossy(base).into_owned();
        let head_end = text.find("DATA").unwrap();
        let head = text[..head_end].replace("WIDTH 40", "WIDTH 400000000").replace("POINTS 40", "POINTS 400000000");
        let mut bytes = head.into_bytes();
        bytes.extend_from_slice(&base[head_end..]);
        assert!(matches!(io_pcd::parse_pcd(&bytes, "big.pcd"), Err(Error::FileFormat { .. })));
    }
}
