//! One take through the steps of STORE.md ("How rows are made"): the markers on their grid
//! (skipped when inputs and settings are unchanged), clean-up and resampling, the fit, the
//! events on the frame grid, the objects, the rows, the clips and their text, mirroring, and
//! the write (with the fit sheet).

use std::borrow::Cow;
use std::path::Path;

use lingo_body::MarkerLayout;
use lingo_scene::spec::Mobility;
use lingo_schemas::{ClipRow, FrameRow, Record};
use sha2::{Digest, Sha256};

use super::{BodyTrack, Pipeline, PipelineError, TakeReport, TakeStatus};
use crate::cleanup::{LabelTrust, clean};
use crate::clips::{Advance, Contact, cut_clips};
use crate::events::{TakeEvents, take_events};
use crate::fit::residuals::{OutlierRule, marker_residuals};
use crate::fit::{FitConfig, FrameFit, MarkerObs};
use crate::frames::{
    MarkerTrack, PosedJoints, STORE_FPS, WorldTransform, pose_joints, resample_markers,
    store_frame_of,
};
use crate::mirror::{marker_mirror_map, mirror_clip, mirror_frame};
use crate::objects::{Binding, ObjectInit, ObjectTracks, Pose, bind_objects};
use crate::store::{TakeOutput, TakeSource, TakeState, check_id, write_builtin_scene, write_take};
use crate::takes::{RawTake, effective_input_hash};

/// A take read, its markers on their source grid and what its output is keyed by.
struct Prepared<'p> {
    take: RawTake,
    layout: Cow<'p, MarkerLayout>,
    layout_note: Option<String>,
    track: MarkerTrack,
    events: TakeEvents,
    input_hash: String,
    settings_hash: String,
}

/// The take's events on the store's frame grid.
struct GridEvents {
    advances: Vec<Advance>,
    bindings: Vec<Binding>,
}

/// A frame's per-marker residuals as stored: one per layout marker, NaN where not seen;
/// empty when the solver reported none (or not one per marker).
fn residual_row(residuals: &[Option<f64>], markers: usize) -> Vec<f32> {
    if residuals.len() != markers {
        return Vec::new();
    }
    residuals.iter().map(|r| r.map_or(f32::NAN, |v| v as f32)).collect()
}

/// `sim` for a take whose markers came from the simulated actor, else `capture`.
fn take_source(m: &lingo_schemas::TakeManifest) -> TakeSource {
    if m.sources.iter().any(|s| s.kind == lingo_schemas::SourceKind::Simulated) {
        TakeSource::Sim
    } else {
        TakeSource::Capture
    }
}

/// Who labelled the take's markers: the capture system (a VICON live take, a C3D or CSM
/// import, a replay of either) unless a simulated actor made them.
fn label_trust(m: &lingo_schemas::TakeManifest) -> LabelTrust {
    use lingo_schemas::SourceKind;
    let kinds = || m.sources.iter().map(|s| s.kind);
    if kinds().any(|k| k == SourceKind::Simulated)
        || !kinds().any(|k| matches!(k, SourceKind::Vicon | SourceKind::Replay))
    {
        LabelTrust::Unverified
    } else {
        LabelTrust::System
    }
}

/// Fails a take that shows too few of its layout's markers to fit (another marker set).
fn check_marker_set(track: &MarkerTrack, layout: &MarkerLayout) -> Result<(), PipelineError> {
    let seen: Vec<&str> = track
        .names
        .iter()
        .enumerate()
        .filter(|(i, _)| track.frames.iter().any(|f| f[*i].is_some()))
        .map(|(_, n)| n.as_str())
        .collect();
    if seen.len() >= FitConfig::default().min_visible || track.frames.is_empty() {
        return Ok(());
    }
    Err(PipelineError::TooFewMarkers {
        layout: layout.name.clone(),
        seen: seen.len(),
        total: track.names.len(),
        names: if seen.is_empty() { "none".into() } else { seen.join(", ") },
    })
}

/// Mean and 95th percentile of the per-frame marker RMS, millimetres.
fn rms_summary(body: &BodyTrack, report: &mut TakeReport) {
    let mut rms: Vec<f64> =
        body.frames.iter().map(|f| f.marker_rms_m * 1000.0).filter(|v| v.is_finite()).collect();
    if !rms.is_empty() {
        report.fit_rms_mm_mean = Some(rms.iter().sum::<f64>() / rms.len() as f64);
        rms.sort_by(f64::total_cmp);
        report.fit_rms_mm_p95 = Some(rms[((rms.len() - 1) as f64 * 0.95).round() as usize]);
    }
}

/// Per-marker residual summary of the fit, and a warning (report and log) for each marker
/// fitted far worse than the others.
fn residual_summary(layout: &MarkerLayout, body: &BodyTrack, report: &mut TakeReport) {
    let names: Vec<String> = layout.markers.iter().map(|m| m.name.clone()).collect();
    let rows = body.frames.iter().map(|f| f.marker_residual_m.as_slice());
    report.marker_residuals = marker_residuals(&names, rows);
    report.residual_outliers = OutlierRule::default().outliers(&report.marker_residuals);
    for o in &report.residual_outliers {
        let message = o.message();
        tracing::warn!(take = %report.take_id, "{message}");
        report.warnings.push(message);
    }
}

/// Step 4: instruction advances and grasp/release pairs on the frame grid of `n` frames.
fn events_on_grid(
    ev: &TakeEvents,
    track: &MarkerTrack,
    n: usize,
    warn: &mut Vec<String>,
) -> GridEvents {
    warn.extend(ev.warnings.iter().cloned());
    let frame_of = |host_ns: i64| store_frame_of(track.time_of_host_ns(host_ns), STORE_FPS, n);
    let advances: Vec<Advance> = ev
        .advances
        .iter()
        .map(|(t, i)| Advance { frame: frame_of(*t), instruction: i.clone() })
        .collect();
    if advances.is_empty() {
        warn.push("no instruction advances: the take has no clips".into());
    }
    let mut bindings: Vec<Binding> = Vec::new();
    for mark in &ev.marks {
        let f = frame_of(mark.host_ns);
        if mark.grasp {
            bindings.push(Binding {
                hand: mark.hand,
                object_id: mark.object_id.clone(),
                grasp_frame: f,
                release_frame: None,
            });
        } else if let Some(b) = bindings.iter_mut().rev().find(|b| {
            b.release_frame.is_none() && b.hand == mark.hand && b.object_id == mark.object_id
        }) {
            b.release_frame = Some(f.max(b.grasp_frame + 1));
        } else {
            warn.push(format!(
                "release of '{}' by the {} hand without a grasp; ignored",
                mark.object_id,
                mark.hand.as_str()
            ));
        }
    }
    GridEvents { advances, bindings }
}

/// The hand-held objects of a built-in scene at their scene pose (box centre).
fn scene_objects(spec: &lingo_scene::spec::InteractionSpec) -> Vec<ObjectInit> {
    spec.objects
        .iter()
        .filter(|o| o.mobility == Mobility::HandHeld)
        .map(|o| {
            let c = o.aabb.center();
            ObjectInit {
                id: o.id.clone(),
                pose: Pose {
                    rotation: nalgebra::UnitQuaternion::identity(),
                    translation: nalgebra::Vector3::new(
                        f64::from(c[0]),
                        f64::from(c[1]),
                        f64::from(c[2]),
                    ),
                },
            }
        })
        .collect()
}

/// The frames table's rows of the original take.
fn frame_rows(
    m: &lingo_schemas::TakeManifest,
    body: &BodyTrack,
    posed: &[PosedJoints],
    tracks: &ObjectTracks,
    flags: &[Vec<u8>],
    markers: usize,
) -> Vec<FrameRow> {
    let betas: Vec<f32> = body.betas.iter().map(|&b| b as f32).collect();
    body.frames
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let mut poses = [0.0f32; lingo_schemas::store::POSE_DIM];
            for (p, v) in poses.iter_mut().zip(&f.pose) {
                *p = *v as f32;
            }
            FrameRow {
                scene_id: m.scene_id.clone(),
                take_id: m.take_id.clone(),
                frame_index: k as u32,
                time_s: k as f64 / STORE_FPS,
                poses,
                trans: f.trans.map(|v| v as f32),
                betas: betas.clone(),
                joints: posed[k].motion_joints(),
                objects: tracks.poses[k].clone(),
                contact_left: tracks.contact[k][0],
                contact_right: tracks.contact[k][1],
                mirrored: false,
                marker_rms_m: f.marker_rms_m as f32,
                marker_flags: flags[k].clone(),
                marker_residual_m: residual_row(&f.marker_residual_m, markers),
            }
        })
        .collect()
}

impl Pipeline<'_> {
    /// Every step of one take; its report is filled in as the steps go.
    pub(super) fn take_inner(
        &self,
        dir: &Path,
        report: &mut TakeReport,
    ) -> Result<TakeStatus, PipelineError> {
        let mut p = self.prepare(dir, report)?;
        if self.unchanged(&p, report) {
            return Ok(TakeStatus::Skipped);
        }
        report.warnings.extend(p.layout_note.take());
        check_marker_set(&p.track, &p.layout)?;
        let trust = label_trust(&p.take.manifest);
        let (markers, flags) = self.clean_and_resample(&mut p.track, trust, report);
        let m = &p.take.manifest;
        let body = self.fit(&m.take_id, &p.layout, &markers, report)?;
        let posed = self.pose(&body)?;
        let grid = events_on_grid(&p.events, &p.track, markers.len(), &mut report.warnings);
        let tracks = self.objects(&m.scene_id, &grid.bindings, &posed, &mut report.warnings)?;
        let frames = frame_rows(m, &body, &posed, &tracks, &flags, p.track.names.len());
        let clips = self.clips(m, &grid, &tracks, &posed, report);
        let (mirrored_frames, all_clips) = self.mirror(&p.track.names, &frames, &clips, &body)?;
        FrameRow::validate(&frames)
            .map_err(|e| PipelineError::Rows { table: "frames", source: Box::new(e) })?;
        ClipRow::validate(&all_clips)
            .map_err(|e| PipelineError::Rows { table: "clips", source: Box::new(e) })?;
        let out = TakeOutput {
            state: TakeState {
                take_id: m.take_id.clone(),
                scene_id: m.scene_id.clone(),
                input_hash: p.input_hash.clone(),
                settings_hash: p.settings_hash.clone(),
                frames: frames.len(),
                clips: clips.len(),
                mirrored: self.settings.mirror,
                source: take_source(m),
                source_mirrored: false,
                marker_layout: p.layout.name.clone(),
                marker_names: p.track.names.clone(),
            },
            frames,
            mirrored_frames,
            clips: all_clips,
        };
        write_take(&self.paths, &out)?;
        if self.sheets {
            self.write_sheet(&m.take_id, &markers, &body, &mut report.warnings)?;
        }
        // The manifest names every finished take as soon as it is written, so a run killed
        // later leaves a store whose manifest matches its Parquet files.
        self.rewrite_manifest()?;
        Ok(TakeStatus::Processed)
    }

    /// Step 1: reads the take and puts its layout's markers on the source grid; hashes the
    /// inputs (the markers and the events at their times on the take's timeline, not the
    /// host clock) and the settings (with the take's layout).
    fn prepare(&self, dir: &Path, report: &mut TakeReport) -> Result<Prepared<'_>, PipelineError> {
        let take = RawTake::read(dir)?;
        let m = &take.manifest;
        report.take_id = m.take_id.clone();
        report.scene_id = Some(m.scene_id.clone());
        check_id("take id", &m.take_id)?;
        check_id("scene id", &m.scene_id)?;
        let world = WorldTransform::new(m.calibration.as_ref());
        let (layout, layout_note) = self.take_layout(&m.marker_layout);
        let track = MarkerTrack::from_frames(&take.frames, &layout, &world)?;
        let events = take_events(&take.events);
        let input_hash = effective_input_hash(&take, &events, |t| track.time_of_host_ns(t))
            .map_err(PipelineError::InputHash)?;
        let settings_hash =
            hex::encode(Sha256::digest(format!("{}{}", self.settings_hash, layout.to_json())));
        Ok(Prepared { take, layout, layout_note, track, events, input_hash, settings_hash })
    }

    /// Whether the store already holds this take for these inputs and settings.
    fn unchanged(&self, p: &Prepared<'_>, report: &mut TakeReport) -> bool {
        let state_path = self.paths.state_file(&p.take.manifest.take_id);
        let Some(s) = crate::store::TakeState::load(&state_path) else { return false };
        let same = s.input_hash == p.input_hash
            && s.settings_hash == p.settings_hash
            && self.paths.frames_dir(&s.scene_id, &s.take_id).join("original.parquet").is_file()
            && self.paths.clips_file(&s.scene_id, &s.take_id).is_file()
            && (!self.sheets || self.sheet_path(&s.take_id).is_file());
        if same {
            report.frames = s.frames;
            report.clips = s.clips;
        }
        same
    }

    /// Steps 2 and 3a: clean-up on the source grid (swap repairs by the rule for `trust`, each
    /// noted in the report), then resampling to the store rate.
    fn clean_and_resample(
        &self,
        track: &mut MarkerTrack,
        trust: LabelTrust,
        report: &mut TakeReport,
    ) -> (Vec<MarkerObs>, Vec<Vec<u8>>) {
        report.warnings.append(&mut track.warnings);
        report.source_frames = track.frames.len();
        let cfg = &self.settings.cleanup;
        let (flags, stats) = clean(&mut track.frames, &track.names, track.rate_hz, trust, cfg);
        const NOTED: usize = 5;
        for r in stats.swap_repairs.iter().take(NOTED) {
            report.warnings.push(format!("clean-up: {}", r.reason));
        }
        if stats.swap_repairs.len() > NOTED {
            report.warnings.push(format!(
                "clean-up: {} more swap repairs (see the report's cleanup.swap_repairs)",
                stats.swap_repairs.len() - NOTED
            ));
        }
        report.cleanup = stats;
        let (markers, frame_flags) =
            resample_markers(&track.frames, &flags, track.rate_hz, STORE_FPS);
        report.frames = markers.len();
        (markers, frame_flags)
    }

    /// Step 3b: the body fit, checked to give one pose per store frame.
    fn fit(
        &self,
        take_id: &str,
        layout: &MarkerLayout,
        markers: &[MarkerObs],
        report: &mut TakeReport,
    ) -> Result<BodyTrack, PipelineError> {
        let body = self.solver.solve(take_id, layout, markers)?;
        if body.frames.len() != markers.len() {
            return Err(PipelineError::FrameCount {
                found: body.frames.len(),
                expected: markers.len(),
            });
        }
        for (frame, f) in body.frames.iter().enumerate() {
            if f.pose.len() != lingo_body::POSE_LEN
                || !f.pose.iter().chain(&f.trans).all(|v| v.is_finite())
            {
                return Err(PipelineError::BadFrame { frame, values: f.pose.len() });
            }
        }
        rms_summary(&body, report);
        residual_summary(layout, &body, report);
        Ok(body)
    }

    /// Step 3c: the joints of every fitted frame by forward kinematics.
    fn pose(&self, body: &BodyTrack) -> Result<Vec<PosedJoints>, PipelineError> {
        let model = self.solver.model();
        let mut ws = model.workspace();
        body.frames
            .iter()
            .enumerate()
            .map(|(frame, f)| {
                pose_joints(model, &mut ws, &body.betas, &f.pose, f.trans)
                    .map_err(|source| PipelineError::Pose { frame, source })
            })
            .collect()
    }

    /// Step 5: hand-held objects of the scene, carried by the hand between grasp and
    /// release (none for a scene that is not built in).
    fn objects(
        &self,
        scene_id: &str,
        bindings: &[Binding],
        posed: &[PosedJoints],
        warn: &mut Vec<String>,
    ) -> Result<ObjectTracks, PipelineError> {
        let objects = match lingo_scene::builtin::spec(scene_id) {
            Ok(spec) => {
                write_builtin_scene(&self.paths, scene_id)?;
                scene_objects(&spec)
            }
            Err(_) => {
                warn.push(format!(
                    "scene '{scene_id}' is not built in: object poses unknown, none stored"
                ));
                Vec::new()
            }
        };
        let window = (self.settings.grasp_window_s * STORE_FPS).round() as usize;
        let tracks = bind_objects(&objects, bindings, posed, window);
        warn.extend(tracks.warnings.iter().cloned());
        Ok(tracks)
    }

    /// Step 6: clips from one instruction advance to the next, with their paraphrases.
    fn clips(
        &self,
        m: &lingo_schemas::TakeManifest,
        grid: &GridEvents,
        tracks: &ObjectTracks,
        posed: &[PosedJoints],
        report: &mut TakeReport,
    ) -> Vec<ClipRow> {
        let contacts: Vec<Contact> = grid
            .bindings
            .iter()
            .zip(&tracks.contact_frames)
            .map(|(b, c)| Contact { binding: b.clone(), contact_frame: *c })
            .collect();
        let (mut clips, clip_warnings) =
            cut_clips(&m.scene_id, &m.take_id, &grid.advances, &contacts, posed);
        report.warnings.extend(clip_warnings);
        for c in &mut clips {
            let (v, w) = self.paraphraser.variants(&c.text);
            c.text_variants = v;
            report.warnings.extend(w);
        }
        report.clips = clips.len();
        clips
    }

    /// Step 7: the mirrored frames, and the clips with their mirrors (when mirroring).
    fn mirror(
        &self,
        names: &[String],
        frames: &[FrameRow],
        clips: &[ClipRow],
        body: &BodyTrack,
    ) -> Result<(Vec<FrameRow>, Vec<ClipRow>), PipelineError> {
        let mut all_clips: Vec<ClipRow> = clips.to_vec();
        if !self.settings.mirror {
            return Ok((Vec::new(), all_clips));
        }
        let map = marker_mirror_map(names);
        // The translation mirrors about the take's body's own pelvis (the fitted betas).
        let rest_pelvis = self.solver.model().shaped_joints(&body.betas)?[0];
        let mirrored = frames.iter().map(|f| mirror_frame(f, &map, rest_pelvis)).collect();
        all_clips.extend(clips.iter().map(mirror_clip));
        Ok((mirrored, all_clips))
    }

    /// Draws the fit sheet of a processed take from the solver's sample fits.
    fn write_sheet(
        &self,
        take_id: &str,
        markers: &[MarkerObs],
        body: &BodyTrack,
        warnings: &mut Vec<String>,
    ) -> Result<(), PipelineError> {
        if body.sheet.is_empty() {
            warnings.push("the solver gave no frames for a fit sheet; none written".into());
            return Ok(());
        }
        let frames: Vec<(&MarkerObs, &FrameFit)> = body
            .sheet
            .iter()
            .filter_map(|(k, fit)| markers.get(*k).map(|obs| (obs, fit)))
            .collect();
        let img = crate::fit::sheet::draw(&frames, self.solver.model().parents());
        let path = self.sheet_path(take_id);
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)
                .map_err(|source| PipelineError::Io { file: dir.display().to_string(), source })?;
        }
        Ok(crate::fit::sheet::write_png(&path, &img)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track(seen: usize, total: usize) -> MarkerTrack {
        let frame: MarkerObs = (0..total).map(|i| (i < seen).then_some([0.0; 3])).collect();
        MarkerTrack {
            rate_hz: 30.0,
            first_frame_number: 0,
            frames: vec![frame; 3],
            capture_ns: vec![Some(0); 3],
            names: (0..total).map(|i| format!("M{i}")).collect(),
            warnings: vec![],
        }
    }

    #[test]
    fn labels_are_the_capture_systems_unless_a_simulated_actor_made_them() {
        use lingo_schemas::{SourceInfo, SourceKind};
        let source = |kind| SourceInfo {
            name: "s".into(),
            kind,
            frame: "vicon_z_up_mm".into(),
            units: "mm".into(),
            nominal_rate_hz: Some(120.0),
        };
        let trust = |kinds: &[SourceKind]| {
            label_trust(&lingo_schemas::TakeManifest {
                schema_version: "1.1".into(),
                take_id: "t".into(),
                scene_id: "s".into(),
                actor: lingo_schemas::ActorInfo { id: "a".into(), height_m: None, notes: None },
                marker_layout: "plug-in-gait".into(),
                sources: kinds.iter().map(|k| source(*k)).collect(),
                calibration: None,
                planner_seed: 0,
                start_unix_ns: 0,
                stop_unix_ns: None,
                software_version: "test".into(),
                segments: vec![],
                host_epoch_unix_ns: None,
                recorder_failure: None,
                repairs: vec![],
            })
        };
        assert_eq!(trust(&[SourceKind::Vicon, SourceKind::Headset]), LabelTrust::System);
        assert_eq!(trust(&[SourceKind::Replay, SourceKind::Replay]), LabelTrust::System);
        assert_eq!(trust(&[SourceKind::Simulated, SourceKind::Headset]), LabelTrust::Unverified);
        assert_eq!(trust(&[SourceKind::Headset]), LabelTrust::Unverified);
    }

    #[test]
    fn a_take_of_another_marker_set_is_refused_naming_what_it_has() {
        let layout = MarkerLayout::named("plug-in-gait").unwrap();
        let e = check_marker_set(&track(4, 41), &layout).unwrap_err().to_string();
        assert!(e.contains("only 4 of the 41 markers of layout 'plug-in-gait'"), "{e}");
        assert!(e.contains("M0, M1, M2, M3") && e.contains("--layout"), "{e}");
        assert!(check_marker_set(&track(6, 41), &layout).is_ok());
    }
}
