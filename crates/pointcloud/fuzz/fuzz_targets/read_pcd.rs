//! libFuzzer target: arbitrary bytes into the PCD parser (`io_pcd::parse_pcd`, the in-memory
//! reader behind `read_pcd`). Any input must give a consistent cloud or a `FileFormat` error,
//! never a panic, abort or runaway allocation; a parsed cloud must survive a binary round trip.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pointcloud::{Error, io_pcd};

fuzz_target!(|data: &[u8]| {
    match io_pcd::parse_pcd(data, "fuzz.pcd") {
        Ok(cloud) => {
            assert!(cloud.validate().is_ok(), "inconsistent cloud: {:?}", cloud.validate());
            if let Ok(bytes) = io_pcd::encode_pcd(&cloud, io_pcd::PcdData::Binary) {
                let back = io_pcd::parse_pcd(&bytes, "roundtrip.pcd").expect("re-reading our own binary PCD");
                assert_eq!(back.points.len(), cloud.points.len());
                assert_eq!((back.width, back.height), (cloud.width, cloud.height));
            }
        }
        Err(Error::FileFormat { path, .. }) => assert_eq!(path, "fuzz.pcd"),
        Err(e) => panic!("unexpected error kind for malformed bytes: {e}"),
    }
});
