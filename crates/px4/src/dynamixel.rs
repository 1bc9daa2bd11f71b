//! The screwdriver: a Dynamixel XM540-W150 on Protocol 2.0 over a serial port (U2D2), through
//! the `dynamixel2` crate.
//!
//! Operating mode: **Current-based Position Control (5)**. It is the XM540's only mode that limits
//! both the current and the speed while turning: Goal Current (102) caps the current, Profile
//! Velocity (112) caps the speed, and a Goal Position (116) far ahead in the turning direction
//! keeps it turning until the screw head seats and the current reaches the cap (the paper's
//! "current control mode with limited speed", Sec. IV-E). Current Control (0) has no speed limit
//! and Velocity Control (1) ignores Goal Current. Goal Current and Profile Velocity are RAM, so
//! they can change while the torque is on; Current Limit (38) is EEPROM and is written only with
//! the torque off, at start, as a firmware cap.
//!
//! The torque is switched off by [`Screwdriver::torque_off`] and again when the driver is dropped,
//! so every exit path (return, error, panic unwinding) leaves it off.

use aeroscrew_onboard::{ServoCommand, ServoFeedback};
use dynamixel2::Bus;
use std::f64::consts::TAU;
use std::path::Path;

/// Control-table addresses of the XM540-W150 (Protocol 2.0) that this project uses.
pub mod reg {
    /// Model Number (2 bytes, read only).
    pub const MODEL_NUMBER: u16 = 0;
    /// ID (1, EEPROM).
    pub const ID: u16 = 7;
    /// Operating Mode (1, EEPROM).
    pub const OPERATING_MODE: u16 = 11;
    /// Current Limit (2, EEPROM), units of [`super::CURRENT_UNIT_A`].
    pub const CURRENT_LIMIT: u16 = 38;
    /// Velocity Limit (4, EEPROM), units of [`super::VELOCITY_UNIT_RAD_S`].
    pub const VELOCITY_LIMIT: u16 = 44;
    /// Torque Enable (1).
    pub const TORQUE_ENABLE: u16 = 64;
    /// Hardware Error Status (1).
    pub const HARDWARE_ERROR_STATUS: u16 = 70;
    /// Goal Current (2, signed).
    pub const GOAL_CURRENT: u16 = 102;
    /// Profile Velocity (4).
    pub const PROFILE_VELOCITY: u16 = 112;
    /// Goal Position (4, signed).
    pub const GOAL_POSITION: u16 = 116;
    /// Moving (1).
    pub const MOVING: u16 = 122;
    /// Present Current (2, signed).
    pub const PRESENT_CURRENT: u16 = 126;
    /// Present Velocity (4, signed).
    pub const PRESENT_VELOCITY: u16 = 128;
    /// Present Position (4, signed, multi-turn in mode 5).
    pub const PRESENT_POSITION: u16 = 132;
}

/// Model Number of the XM540-W150.
pub const XM540_W150: u16 = 1120;
/// Operating Mode value of Current-based Position Control.
pub const MODE_CURRENT_BASED_POSITION: u8 = 5;
/// Current unit, A (2.69 mA).
pub const CURRENT_UNIT_A: f64 = 2.69e-3;
/// Velocity unit, rad/s (0.229 rev/min).
pub const VELOCITY_UNIT_RAD_S: f64 = 0.229 * TAU / 60.0;
/// Position unit, rad (4096 per turn).
pub const POSITION_UNIT_RAD: f64 = TAU / 4096.0;
/// Largest Current Limit of the XM540-W150, units.
pub const CURRENT_LIMIT_MAX: u16 = 2047;
/// How far ahead the goal position is set while turning: 20 turns, beyond any thread here and
/// inside the mode's +-256-turn range.
pub const GOAL_AHEAD_RAD: f64 = 20.0 * TAU;

/// Present current in A from the register value.
pub fn current_a(raw: i16) -> f64 {
    raw as f64 * CURRENT_UNIT_A
}

/// The register value for a current in A (rounded down so the cap is never exceeded).
pub fn current_raw(a: f64) -> u16 {
    (a.abs() / CURRENT_UNIT_A)
        .floor()
        .min(CURRENT_LIMIT_MAX as f64) as u16
}

/// The register value for a speed in rad/s (at least 1: 0 would mean "no limit").
pub fn velocity_raw(rad_s: f64) -> u32 {
    (rad_s.abs() / VELOCITY_UNIT_RAD_S).round().max(1.0) as u32
}

/// Errors of the servo link.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// The port could not be opened.
    #[error("cannot open the servo port `{port}`: {source}")]
    Open {
        /// Port.
        port: String,
        /// Cause.
        source: std::io::Error,
    },
    /// A transfer failed.
    #[error("servo ID {id}: {what}: {error}")]
    Transfer {
        /// ID.
        id: u8,
        /// Which transfer.
        what: &'static str,
        /// Cause.
        error: String,
    },
    /// The servo is not the one the runtime is configured for.
    #[error("servo ID {id} is model {model}, not an XM540-W150 (model number {XM540_W150})")]
    WrongModel {
        /// ID.
        id: u8,
        /// Model number read.
        model: u16,
    },
    /// The configured current or speed is beyond what the servo allows.
    #[error("{0}")]
    Limits(String),
}

/// The screwdriver servo.
pub struct Screwdriver {
    bus: Bus<Vec<u8>, Vec<u8>>,
    id: u8,
    last: Option<ServoCommand>,
    position0: Option<i32>,
    torque_on: bool,
}

impl std::fmt::Debug for Screwdriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Screwdriver").field("id", &self.id).finish()
    }
}

fn transfer<T>(
    id: u8,
    what: &'static str,
    r: Result<T, dynamixel2::TransferError>,
) -> Result<T, ServoError> {
    r.map_err(|e| ServoError::Transfer {
        id,
        what,
        error: e.to_string(),
    })
}

impl Screwdriver {
    /// Open the port, check the model, switch the torque off, set Current-based Position
    /// Control and the current cap for `current_limit_a`; refuses a speed limit above the servo's
    /// Velocity Limit.
    pub fn open(
        port: &Path,
        baud: u32,
        id: u8,
        current_limit_a: f64,
        speed_limit: f64,
    ) -> Result<Self, ServoError> {
        let mut bus = Bus::open(port, baud).map_err(|source| ServoError::Open {
            port: port.display().to_string(),
            source,
        })?;
        let model = transfer(id, "read Model Number", bus.read_u16(id, reg::MODEL_NUMBER))?.data;
        if model != XM540_W150 {
            return Err(ServoError::WrongModel { id, model });
        }
        let mut s = Self {
            bus,
            id,
            last: None,
            position0: None,
            torque_on: true,
        };
        s.torque_off()?;
        let b = &mut s.bus;
        let mode = transfer(
            id,
            "read Operating Mode",
            b.read_u8(id, reg::OPERATING_MODE),
        )?
        .data;
        if mode != MODE_CURRENT_BASED_POSITION {
            transfer(
                id,
                "write Operating Mode",
                b.write_u8(id, reg::OPERATING_MODE, MODE_CURRENT_BASED_POSITION),
            )?;
        }
        let cap = current_raw(current_limit_a);
        if cap == 0 || current_limit_a > CURRENT_LIMIT_MAX as f64 * CURRENT_UNIT_A {
            return Err(ServoError::Limits(format!(
                "the current limit {current_limit_a:.3} A is outside what the XM540-W150 allows (0.003 .. {:.2} A)",
                CURRENT_LIMIT_MAX as f64 * CURRENT_UNIT_A
            )));
        }
        let cur = transfer(id, "read Current Limit", b.read_u16(id, reg::CURRENT_LIMIT))?.data;
        if cur != cap {
            transfer(
                id,
                "write Current Limit",
                b.write_u16(id, reg::CURRENT_LIMIT, cap),
            )?;
        }
        let vmax = transfer(
            id,
            "read Velocity Limit",
            b.read_u32(id, reg::VELOCITY_LIMIT),
        )?
        .data;
        if velocity_raw(speed_limit) > vmax {
            return Err(ServoError::Limits(format!(
                "the speed limit {speed_limit:.3} rad/s is above the servo's Velocity Limit ({:.3} rad/s)",
                vmax as f64 * VELOCITY_UNIT_RAD_S
            )));
        }
        Ok(s)
    }

    /// Switch the torque off (idempotent on the wire: always sent).
    pub fn torque_off(&mut self) -> Result<(), ServoError> {
        let r = self.bus.write_u8(self.id, reg::TORQUE_ENABLE, 0);
        transfer(self.id, "write Torque Enable 0", r)?;
        self.torque_on = false;
        self.last = Some(ServoCommand::default());
        Ok(())
    }

    /// Whether the torque was last switched on.
    pub fn torque_on(&self) -> bool {
        self.torque_on
    }

    /// Apply a command (only what changed goes on the wire). A non-finite command switches the
    /// torque off.
    pub fn command(&mut self, cmd: &ServoCommand) -> Result<(), ServoError> {
        let valid = cmd.velocity.is_finite() && cmd.current_limit.is_finite();
        let cmd = if valid { *cmd } else { ServoCommand::default() };
        if self.last == Some(cmd) {
            return Ok(());
        }
        if !cmd.enabled {
            return self.torque_off();
        }
        let id = self.id;
        let b = &mut self.bus;
        transfer(
            id,
            "write Goal Current",
            b.write_u16(id, reg::GOAL_CURRENT, current_raw(cmd.current_limit)),
        )?;
        transfer(
            id,
            "write Profile Velocity",
            b.write_u32(id, reg::PROFILE_VELOCITY, velocity_raw(cmd.velocity)),
        )?;
        if !self.torque_on {
            transfer(
                id,
                "write Torque Enable 1",
                b.write_u8(id, reg::TORQUE_ENABLE, 1),
            )?;
            self.torque_on = true;
        }
        let present = transfer(
            id,
            "read Present Position",
            b.read_u32(id, reg::PRESENT_POSITION),
        )?
        .data as i32;
        let ahead = (GOAL_AHEAD_RAD / POSITION_UNIT_RAD) as i64 * cmd.velocity.signum() as i64;
        let goal = (present as i64 + ahead).clamp(-1_048_575, 1_048_575) as i32;
        transfer(
            id,
            "write Goal Position",
            b.write_u32(id, reg::GOAL_POSITION, goal as u32),
        )?;
        self.last = Some(cmd);
        Ok(())
    }

    /// Present current (A) and position (rad, from where the driver first read it), in one
    /// transfer of registers 126-135.
    pub fn read(&mut self) -> Result<ServoFeedback, ServoError> {
        let r = self.bus.read(self.id, reg::PRESENT_CURRENT, 10);
        let d = transfer(self.id, "read Present Current..Position", r)?.data;
        if d.len() < 10 {
            return Err(ServoError::Transfer {
                id: self.id,
                what: "read Present Current..Position",
                error: format!("{} bytes instead of 10", d.len()),
            });
        }
        let current = i16::from_le_bytes([d[0], d[1]]);
        let pos = i32::from_le_bytes([d[6], d[7], d[8], d[9]]);
        let p0 = *self.position0.get_or_insert(pos);
        Ok(ServoFeedback {
            current: current_a(current),
            position: (pos.wrapping_sub(p0)) as f64 * POSITION_UNIT_RAD,
        })
    }
}

impl Drop for Screwdriver {
    fn drop(&mut self) {
        // Best effort: the link may be gone; the servo then keeps whatever it had, which is why
        // the runtime switches the torque off explicitly on every exit path before this.
        let _ = self.bus.write_u8(self.id, reg::TORQUE_ENABLE, 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn units_follow_the_xm540_control_table() {
        // 0.5 N m at 1.66 N m/A is 0.301 A: 111 units of 2.69 mA.
        assert_eq!(current_raw(0.5 / 1.66), 111);
        assert!((current_a(111) - 0.2986).abs() < 1e-4);
        // 1.25 rad/s = 11.94 rev/min = 52 units of 0.229 rev/min.
        assert_eq!(velocity_raw(1.25), 52);
        // One turn is 4096 units.
        assert!((4096.0 * POSITION_UNIT_RAD - TAU).abs() < 1e-12);
    }
}
