//! libFuzzer target: arbitrary bytes into the PLY parser (`io_ply::parse_ply`, the in-memory
//! reader behind `read_ply`). Any input must give a consistent cloud or a `FileFormat` error,
//! never a panic, abort or runaway allocation; a parsed cloud must survive a binary round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pointcloud::{Error, io_ply};

fuzz_target!(|data: &[u8]| {
    match io_ply::parse_ply(data, "fuzz.ply") {
        Ok(cloud) => {
            assert!(cloud.validate().is_ok(), "inconsistent cloud: {:?}", cloud.validate());
            if let Ok(bytes) = io_ply::encode_ply(&cloud, io_ply::PlyFormat::BinaryLittleEndian) {
                let back = io_ply::parse_ply(&bytes, "roundtrip.ply").expect("re-reading our own binary PLY");
                assert_eq!(back.points.len(), cloud.points.len());
            }
        }
        Err(Error::FileFormat { path, .. }) => assert_eq!(path, "fuzz.ply"),
        Err(e) => panic!("unexpected error kind for malformed bytes: {e}"),
    }
});
