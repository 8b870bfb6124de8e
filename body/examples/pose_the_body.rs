//! The body crate on its own: pose the built-in SMPL-X body (or an official `.npz` given as the
//! first argument), take the 28 joints the motion model uses, mirror the pose left/right, and
//! place the built-in marker layout on the posed mesh.
//! Run with `cargo run --release -p lingo-body --example pose_the_body [SMPLX_MODEL.npz]`.

use lingo_body::{BodyModel, BodyParams, MarkerLayout, mirror_pose, select_motion_joints};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let path = std::env::args_os().nth(1).map(std::path::PathBuf::from);
    let model = BodyModel::load_or_builtin(path.as_deref())?;
    let info = model.info();
    println!(
        "{}: {} vertices, {} shape + {} expression coefficients",
        info.source, info.vertices, info.betas, info.expression
    );

    // AMASS layout: 55 joints x axis-angle; bend the left elbow and raise the right shoulder
    let mut pose = vec![0.0; 165];
    pose[3 * 18 + 1] = 1.2;
    pose[3 * 17 + 2] = 0.9;
    let betas = [0.5, -0.3];
    let params = BodyParams { betas: &betas, pose: &pose, trans: [0.0, 0.95, 0.0] };
    let posed = model.skin(&params)?;
    let motion = select_motion_joints(&posed.joints).ok_or("fewer than 55 joints")?;
    println!(
        "pelvis {:.3?}, left wrist {:.3?} (of the 28 motion joints)",
        motion[0], posed.joints[20]
    );

    // mirroring swaps the sides: the mirrored right wrist is where the left one was, x negated
    let mirrored = model.skin(&BodyParams { pose: &mirror_pose(&pose)?, ..params })?;
    let (l, r) = (posed.joints[20], mirrored.joints[21]);
    println!("left wrist {:.3?} mirrors to right wrist {:.3?}", l, r);

    if path.is_none() {
        let markers = MarkerLayout::builtin().bind(&model)?;
        let at = markers.positions(&posed.vertices)?;
        let names = MarkerLayout::builtin().names();
        println!("{} markers; {} at {:.3?}", at.len(), names[0], at[0]);
    }
    Ok(())
}
