//! The CSV flight log: one row per control step, written out every [`FLUSH_PERIOD_S`].

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use holdfast_core::control::{DpStep, Fallback};
use holdfast_core::model::frames::Pose;
use holdfast_core::model::vessel::State;

use super::station::Environment;

pub const HEADER: &str = "t_s,mode,phase,target_x,target_y,target_psi,x_east,y_north,psi,\
u,v,r,z1,z2,psi_err,tau_x,tau_y,tau_sf_x,tau_sf_y,tau_mc_x,tau_mc_y,pwm_steering,pwm_throttle,\
z2_inf,lyapunov_v,mcc_on,fallback,force_east_n,force_north_n,force_std_n,moment_nm,converged,\
goal_psi,weathervaning,tau_ff_x,tau_ff_y,tau_i_x,lean";

/// One control step, as logged.
pub struct Row<'a> {
    pub t: f64,
    pub mode: Option<u32>,
    pub phase: &'a str,
    pub target: &'a Pose,
    pub pose: &'a Pose,
    pub x: &'a State,
    pub step: &'a DpStep,
    pub pwm: (u16, u16),
    pub env: &'a Environment,
}

/// How often (s of the rows' autopilot time) buffered rows are written out: a kill -9 loses
/// at most the rows of this long; a release ([`FlightLog::flush`]), a shutdown or dropping
/// the log loses none.
pub const FLUSH_PERIOD_S: f64 = 1.0;

pub struct FlightLog {
    out: BufWriter<File>,
    /// The time of the row last written out.
    flushed_t: Option<f64>,
}

fn opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.6}")).unwrap_or_default()
}

impl FlightLog {
    pub fn create(path: &Path) -> std::io::Result<Self> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir)?;
        }
        let mut out = BufWriter::new(File::create(path)?);
        writeln!(out, "{HEADER}")?;
        Ok(FlightLog {
            out,
            flushed_t: None,
        })
    }

    /// Add a row; written out when [`FLUSH_PERIOD_S`] has passed since the last one written
    /// out (or the time went back, or either time is not a number: the next row then writes
    /// out again rather than never).
    pub fn write(&mut self, r: &Row) -> std::io::Result<()> {
        self.format(r)?;
        let due = self
            .flushed_t
            .is_none_or(|f| !(0.0..FLUSH_PERIOD_S).contains(&(r.t - f)));
        if due {
            self.out.flush()?;
            self.flushed_t = Some(r.t);
        }
        Ok(())
    }

    fn format(&mut self, r: &Row) -> std::io::Result<()> {
        let s = r.step;
        let fallback = match s.fallback {
            None => "",
            Some(Fallback::NotConverging(_)) => "not_converging",
            Some(Fallback::NonFiniteState) => "non_finite_state",
        };
        writeln!(
            self.out,
            "{:.3},{},{},{:.4},{:.4},{:.5},{:.4},{:.4},{:.5},{:.5},{:.5},{:.5},{:.4},{:.4},{:.5},\
{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{},{},{},{},{},{},{:.3},{:.3},{:.3},{:.3},{},{:.5},{},\
{:.5},{:.5},{:.5},{}",
            r.t,
            r.mode.map(|m| m.to_string()).unwrap_or_default(),
            r.phase,
            r.target.x,
            r.target.y,
            r.target.psi,
            r.pose.x,
            r.pose.y,
            r.pose.psi,
            r.x[0],
            r.x[1],
            r.x[2],
            r.x[3],
            r.x[4],
            r.x[5],
            s.tau[0],
            s.tau[1],
            s.tau_sf[0],
            s.tau_sf[1],
            s.tau_mc[0],
            s.tau_mc[1],
            r.pwm.0,
            r.pwm.1,
            opt(s.z2_inf),
            opt(s.lyapunov_v),
            s.mcc_on as u8,
            fallback,
            r.env.force.force_east,
            r.env.force.force_north,
            r.env.force_std,
            r.env.moment,
            r.env.converged as u8,
            r.env.goal_psi,
            r.env.weathervaning as u8,
            r.env.tau_ff[0],
            r.env.tau_ff[1],
            r.env.tau_i,
            s.lean as u8,
        )
    }

    pub fn flush(&mut self) -> std::io::Result<()> {
        self.out.flush()
    }
}

impl Drop for FlightLog {
    fn drop(&mut self) {
        let _ = self.out.flush();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use holdfast_core::control::PredictError;
    use holdfast_core::model::vessel::Tau;

    #[test]
    fn rows_have_as_many_fields_as_the_header() {
        let dir = holdfast_testkit::scratch_dir("flightlog");
        // A directory that does not exist yet: the log makes it.
        let path = dir.join("logs").join("log.csv");
        let step = DpStep {
            tau: Tau::new(0.1, -0.2),
            tau_sf: Tau::zeros(),
            tau_mc: Tau::zeros(),
            z2_inf: Some(0.3),
            lyapunov_v: None,
            mcc_on: true,
            lean: false,
            fallback: Some(Fallback::NotConverging(PredictError::NonFinite)),
        };
        {
            let mut log = FlightLog::create(&path).unwrap();
            log.write(&Row {
                t: 1.0,
                mode: Some(0),
                phase: "engaged",
                target: &Pose::default(),
                pose: &Pose::new(1.0, 2.0, 0.3),
                x: &State::zeros(),
                step: &step,
                pwm: (1500, 1600),
                env: &Environment::default(),
            })
            .unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0].split(',').count(), lines[1].split(',').count());
        assert!(lines[1].contains(",1,not_converging,"), "{}", lines[1]);
        std::fs::remove_dir_all(dir).ok();
    }

    /// Rows at `ts` (one control step each), written to a fresh log at `path`.
    fn write_rows(log: &mut FlightLog, ts: &[f64]) {
        let step = DpStep::idle(None);
        for &t in ts {
            log.write(&Row {
                t,
                mode: Some(0),
                phase: "engaged",
                target: &Pose::default(),
                pose: &Pose::default(),
                x: &State::zeros(),
                step: &step,
                pwm: (1500, 1500),
                env: &Environment::default(),
            })
            .unwrap();
        }
    }

    #[test]
    fn rows_are_written_out_every_period_and_all_on_drop() {
        let dir = holdfast_testkit::scratch_dir("flightlog-flush");
        let path = dir.join("logs").join("log.csv");
        let on_disk = || std::fs::read_to_string(&path).unwrap().lines().count() - 1;
        let mut log = FlightLog::create(&path).unwrap();
        write_rows(&mut log, &[10.0, 10.1, 10.2]);
        assert_eq!(on_disk(), 1, "only the first row is out before the period");
        write_rows(&mut log, &[10.0 + FLUSH_PERIOD_S]);
        assert_eq!(on_disk(), 4, "the period has passed");
        write_rows(&mut log, &[11.5, 3.0]);
        assert_eq!(on_disk(), 6, "time went back (a reboot): out at once");
        write_rows(&mut log, &[3.1]);
        log.flush().unwrap();
        assert_eq!(on_disk(), 7, "flush (a release)");
        write_rows(&mut log, &[3.2, 3.3]);
        drop(log);
        assert_eq!(on_disk(), 9, "nothing lost when the log is dropped");
        std::fs::remove_dir_all(dir).ok();
    }
}
