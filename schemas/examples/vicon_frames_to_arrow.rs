//! The data contract on its own: two VICON frames as the capture daemon records them, written
//! to an Arrow IPC file (the take format), read back, decoded and validated, and a frame with
//! a non-finite coordinate refused with the row and field named.
//! Run with `cargo run --release -p lingo-schemas --example vicon_frames_to_arrow`; the file it
//! writes opens in pyarrow (`pyarrow.ipc.open_file`).

use arrow_ipc::reader::FileReader;
use arrow_ipc::writer::FileWriter;
use lingo_schemas::vicon::{self, LabeledMarker, SubjectFrame, ViconFrame};
use lingo_schemas::{Record, SCHEMA_VERSION};

fn frame(n: u32, x_mm: f64) -> ViconFrame {
    let host_receive_ns = 1_000_000_000 + i64::from(n) * 10_000_000; // 100 Hz
    ViconFrame {
        frame_number: n,
        hardware_frame_number: Some(n + 1000),
        frame_rate_hz: 100.0,
        timecode: None,
        host_receive_ns,
        est_capture_ns: ViconFrame::estimate_capture_ns(host_receive_ns, 0.004),
        latency_s: 0.004,
        subjects: vec![SubjectFrame {
            name: "actor".into(),
            markers: vec![
                LabeledMarker { name: "LFHD".into(), xyz: [x_mm, 80.0, 1700.0], occluded: false },
                LabeledMarker { name: "RFHD".into(), xyz: [0.0; 3], occluded: true },
            ],
            segments: vec![],
        }],
        unlabeled_markers: vec![[120.0, -40.0, 15.0]],
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let rows = vec![frame(1, 100.0), frame(2, 101.5)];
    let batch = ViconFrame::to_record_batch(&rows)?;
    let path = std::env::temp_dir().join("lingo-example-vicon.arrow");
    let mut writer = FileWriter::try_new(std::fs::File::create(&path)?, &vicon::schema())?;
    writer.write(&batch)?;
    writer.finish()?;
    println!("wrote {} rows (schema {SCHEMA_VERSION}) to {}", batch.num_rows(), path.display());

    let reader = FileReader::try_new(std::fs::File::open(&path)?, None)?;
    for batch in reader {
        let back = ViconFrame::from_record_batch_validated(&batch?)?;
        assert_eq!(back, rows, "the round trip keeps every value");
        println!(
            "read back {} frames; frame 2 LFHD = {:?} mm",
            back.len(),
            back[1].subjects[0].markers[0].xyz
        );
    }

    let mut bad = rows.clone();
    bad[1].subjects[0].markers[0].xyz[2] = f64::NAN;
    match ViconFrame::validate(&bad) {
        Err(e) => println!("a NaN coordinate is refused: {e}"),
        Ok(()) => return Err("validation accepted a NaN coordinate".into()),
    }
    Ok(())
}
