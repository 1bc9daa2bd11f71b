//! `aeroscrew px4 --log FILE.mcap`: every control period's onboard telemetry and motor commands
//! as MCAP with JSON messages (Foxglove, PlotJuggler), written to a temporary file beside the
//! target and renamed when the run ends, so an interrupted run never leaves a half file under the
//! final name. Streamed to disk in zstd chunks: memory does not grow with the mission.

use aeroscrew_onboard::Autopilot;
use mcap::records::MessageHeader;
use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

fn to_io(e: mcap::McapError) -> std::io::Error {
    std::io::Error::other(e.to_string())
}

/// An open log.
pub struct Log {
    w: mcap::Writer<BufWriter<File>>,
    tmp: PathBuf,
    path: PathBuf,
    period_ch: u16,
    seq: u32,
    failed: Option<std::io::Error>,
}

#[derive(serde::Serialize)]
struct PeriodMsg<'a> {
    state: &'a str,
    t: f64,
    p_ht: [f64; 3],
    p_ht_des: [f64; 3],
    q_wb: [f64; 4],
    f_contact_w: [f64; 3],
    alpha_c: f64,
    alpha_h: f64,
    rotor_speeds: [f64; 6],
    actuator_motors: [f32; 6],
}

impl Log {
    /// Create the log (its temporary file).
    pub fn create(path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut name = path
            .file_name()
            .map(|n| n.to_os_string())
            .unwrap_or_default();
        name.push(format!(".tmp{}", std::process::id()));
        let tmp = path.with_file_name(name);
        let file = File::create(&tmp)?;
        let mut w = mcap::WriteOptions::new()
            .create(BufWriter::new(file))
            .map_err(to_io)?;
        let schema = serde_json::json!({"type": "object"}).to_string();
        let sid = w
            .add_schema("aeroscrew.Period", "jsonschema", schema.as_bytes())
            .map_err(to_io)?;
        let period_ch = w
            .add_channel(sid, "/period", "json", &BTreeMap::new())
            .map_err(to_io)?;
        Ok(Self {
            w,
            tmp,
            path: path.to_path_buf(),
            period_ch,
            seq: 0,
            failed: None,
        })
    }

    /// Record one control period (errors are kept and reported by [`Log::finish`]).
    pub fn period(&mut self, stamp_us: u64, a: &Autopilot, control: &[f32; 12]) {
        if self.failed.is_some() {
            return;
        }
        let t = a.telemetry();
        let v = |x: &aeroscrew_onboard::math::Vec3| [x.x, x.y, x.z];
        let msg = PeriodMsg {
            state: a.state().as_str(),
            t: t.t,
            p_ht: v(&t.p_ht),
            p_ht_des: v(&t.p_ht_des),
            q_wb: t.q_wb,
            f_contact_w: v(&t.f_contact_w),
            alpha_c: t.contact.confidence,
            alpha_h: t.hole.confidence,
            rotor_speeds: t.rotor_speeds,
            actuator_motors: [
                control[0], control[1], control[2], control[3], control[4], control[5],
            ],
        };
        self.seq += 1;
        let header = MessageHeader {
            channel_id: self.period_ch,
            sequence: self.seq,
            log_time: stamp_us * 1000,
            publish_time: stamp_us * 1000,
        };
        let r = serde_json::to_vec(&msg)
            .map_err(std::io::Error::other)
            .and_then(|d| self.w.write_to_known_channel(&header, &d).map_err(to_io));
        if let Err(e) = r {
            self.failed = Some(e);
        }
    }

    /// Finish the file and move it to its name.
    pub fn finish(self) -> std::io::Result<()> {
        let Self {
            mut w,
            tmp,
            path,
            failed,
            ..
        } = self;
        let r = match failed {
            Some(e) => Err(e),
            None => w.finish().map_err(to_io).and_then(|_summary| {
                let mut buf = w.into_inner();
                buf.flush()?;
                buf.get_ref().sync_all()?;
                std::fs::rename(&tmp, &path)
            }),
        };
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r
    }
}
