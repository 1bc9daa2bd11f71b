//! A Dynamixel XM540-W150 emulated on a pseudo-terminal, speaking Protocol 2.0 (Ping, Read,
//! Write) for the control-table registers the runtime uses; the stand-in vehicle connects its
//! registers to the simulator's servo.
//!
//! What is emulated: the packet format (header, byte stuffing, CRC-16), status packets with the
//! error field (CRC error, instruction error, data length, access error for writes to read-only
//! registers or to EEPROM with the torque on), the registers listed in [`crate::dynamixel::reg`]
//! plus Firmware Version, LED and Moving. Not emulated: Sync/Bulk Read/Write, Reg Write, Action,
//! Factory Reset, baud-rate changes, return delay and status return level.

use crate::dynamixel::{self, reg};
use aeroscrew_onboard::{ServoCommand, ServoFeedback};
use dynamixel2::checksum::calculate_checksum;
use rustix::fd::OwnedFd;
use std::ffi::OsStr;
use std::os::unix::ffi::OsStrExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

const TABLE_SIZE: usize = 147;
/// First RAM address: EEPROM below it is writable only with the torque off.
const RAM_START: u16 = 64;
const FIRMWARE_VERSION: u16 = 6;
const LED: u16 = 65;

const ERR_INSTRUCTION: u8 = 0x02;
const ERR_CRC: u8 = 0x03;
const ERR_DATA_LENGTH: u8 = 0x05;
const ERR_ACCESS: u8 = 0x07;

/// The emulated control table.
#[derive(Clone, Debug)]
pub struct ControlTable {
    bytes: [u8; TABLE_SIZE],
}

impl ControlTable {
    /// Factory defaults of an XM540-W150 with the given ID (Operating Mode 3, position control;
    /// Current Limit 2047; Velocity Limit 230).
    pub fn new(id: u8) -> Self {
        let mut t = Self {
            bytes: [0; TABLE_SIZE],
        };
        t.set(reg::MODEL_NUMBER, 2, dynamixel::XM540_W150 as u32);
        t.set(FIRMWARE_VERSION, 1, 46);
        t.set(reg::ID, 1, id as u32);
        t.set(8, 1, 1); // Baud Rate: 57600.
        t.set(reg::OPERATING_MODE, 1, 3);
        t.set(reg::CURRENT_LIMIT, 2, dynamixel::CURRENT_LIMIT_MAX as u32);
        t.set(reg::VELOCITY_LIMIT, 4, 230);
        t
    }

    /// Little-endian value of `len` bytes at `addr` (0 outside the table).
    pub fn get(&self, addr: u16, len: usize) -> u32 {
        let a = addr as usize;
        if a + len > TABLE_SIZE {
            return 0;
        }
        let mut v = 0u32;
        for i in (0..len).rev() {
            v = (v << 8) | self.bytes[a + i] as u32;
        }
        v
    }

    /// Store `len` bytes of `value` at `addr` (ignored outside the table).
    pub fn set(&mut self, addr: u16, len: usize, value: u32) {
        let a = addr as usize;
        if a + len <= TABLE_SIZE {
            for i in 0..len {
                self.bytes[a + i] = (value >> (8 * i)) as u8;
            }
        }
    }

    fn id(&self) -> u8 {
        self.get(reg::ID, 1) as u8
    }

    /// The servo command these registers give the simulated servo at shaft angle `theta` (rad):
    /// turning at the profile velocity towards the goal position with the goal current as the
    /// cap, in Current-based Position Control with the torque on; otherwise off.
    pub fn servo_command(&self, theta: f64) -> ServoCommand {
        let on = self.get(reg::TORQUE_ENABLE, 1) == 1
            && self.get(reg::OPERATING_MODE, 1) == dynamixel::MODE_CURRENT_BASED_POSITION as u32;
        if !on {
            return ServoCommand::default();
        }
        let cap = (self.get(reg::GOAL_CURRENT, 2) as u16 as i16)
            .unsigned_abs()
            .min(self.get(reg::CURRENT_LIMIT, 2) as u16);
        let vmax = self.get(reg::VELOCITY_LIMIT, 4);
        let pv = match self.get(reg::PROFILE_VELOCITY, 4) {
            0 => vmax,
            v => v.min(vmax),
        };
        let goal = self.get(reg::GOAL_POSITION, 4) as i32 as f64 * dynamixel::POSITION_UNIT_RAD;
        let err = goal - theta;
        // Inside one unit of the goal the position loop holds; the velocity goes to zero.
        let speed = pv as f64 * dynamixel::VELOCITY_UNIT_RAD_S;
        let velocity = if err.abs() < dynamixel::POSITION_UNIT_RAD {
            0.0
        } else {
            speed.min(err.abs() * 10.0) * err.signum()
        };
        ServoCommand {
            enabled: true,
            velocity,
            current_limit: dynamixel::current_a(cap as i16),
        }
    }

    /// Write the simulated servo's state into the present-value registers.
    pub fn set_present(&mut self, fb: &ServoFeedback, omega: f64) {
        let cur = (fb.current / dynamixel::CURRENT_UNIT_A)
            .round()
            .clamp(i16::MIN as f64, i16::MAX as f64) as i16;
        self.set(reg::PRESENT_CURRENT, 2, cur as u16 as u32);
        let vel = (omega / dynamixel::VELOCITY_UNIT_RAD_S).round() as i32;
        self.set(reg::PRESENT_VELOCITY, 4, vel as u32);
        let pos = (fb.position / dynamixel::POSITION_UNIT_RAD).round() as i32;
        self.set(reg::PRESENT_POSITION, 4, pos as u32);
        self.set(reg::MOVING, 1, (vel != 0) as u32);
    }

    /// Handle one instruction; the status packet's (error, parameters), or `None` for no reply.
    fn execute(&mut self, instruction: u8, params: &[u8]) -> Option<(u8, Vec<u8>)> {
        match instruction {
            0x01 => {
                let m = self.get(reg::MODEL_NUMBER, 2) as u16;
                let f = self.get(FIRMWARE_VERSION, 1) as u8;
                Some((0, vec![m as u8, (m >> 8) as u8, f]))
            }
            0x02 => {
                if params.len() != 4 {
                    return Some((ERR_DATA_LENGTH, vec![]));
                }
                let addr = u16::from_le_bytes([params[0], params[1]]) as usize;
                let len = u16::from_le_bytes([params[2], params[3]]) as usize;
                if addr + len > TABLE_SIZE {
                    return Some((ERR_ACCESS, vec![]));
                }
                Some((0, self.bytes[addr..addr + len].to_vec()))
            }
            0x03 => {
                if params.len() < 3 {
                    return Some((ERR_DATA_LENGTH, vec![]));
                }
                let addr = u16::from_le_bytes([params[0], params[1]]);
                let data = &params[2..];
                let end = addr as usize + data.len();
                let read_only = |a: u16| {
                    a < 6
                        || (reg::HARDWARE_ERROR_STATUS..71).contains(&a)
                        || (120..TABLE_SIZE as u16).contains(&a)
                };
                let torque = self.get(reg::TORQUE_ENABLE, 1) == 1;
                let eeprom = addr < RAM_START;
                if end > TABLE_SIZE
                    || (addr..end as u16).any(read_only)
                    || (eeprom && torque && !(addr..end as u16).all(|a| a == LED))
                {
                    return Some((ERR_ACCESS, vec![]));
                }
                self.bytes[addr as usize..end].copy_from_slice(data);
                Some((0, vec![]))
            }
            _ => Some((ERR_INSTRUCTION, vec![])),
        }
    }
}

/// Remove Protocol 2.0 byte stuffing (FF FF FD FD -> FF FF FD).
fn unstuff(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len());
    let mut i = 0;
    while i < data.len() {
        out.push(data[i]);
        if out.len() >= 3
            && out[out.len() - 3..] == [0xFF, 0xFF, 0xFD]
            && data.get(i + 1) == Some(&0xFD)
        {
            i += 1;
        }
        i += 1;
    }
    out
}

/// Add byte stuffing (FF FF FD -> FF FF FD FD).
fn stuff(data: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(data.len() + 4);
    for &b in data {
        out.push(b);
        if out.len() >= 3 && out[out.len() - 3..] == [0xFF, 0xFF, 0xFD] {
            out.push(0xFD);
        }
    }
    out
}

/// A status packet.
fn status_packet(id: u8, error: u8, params: &[u8]) -> Vec<u8> {
    let mut body = vec![0x55, error];
    body.extend_from_slice(params);
    let stuffed = stuff(&body);
    let mut p = vec![0xFF, 0xFF, 0xFD, 0x00, id];
    let len = (stuffed.len() + 2) as u16;
    p.extend_from_slice(&len.to_le_bytes());
    p.extend_from_slice(&stuffed);
    let crc = calculate_checksum(0, &p);
    p.extend_from_slice(&crc.to_le_bytes());
    p
}

/// Parse instruction packets out of `buf`, answer those for `table`'s ID; consumed bytes are
/// removed from `buf`. Returns the bytes to send back.
pub fn process(buf: &mut Vec<u8>, table: &Mutex<ControlTable>) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(start) = buf.windows(4).position(|w| w == [0xFF, 0xFF, 0xFD, 0x00]) else {
            // Keep a possible partial header.
            let keep = buf.len().min(3);
            buf.drain(..buf.len() - keep);
            return out;
        };
        buf.drain(..start);
        if buf.len() < 7 {
            return out;
        }
        let len = u16::from_le_bytes([buf[5], buf[6]]) as usize;
        if !(3..=1024).contains(&len) {
            buf.drain(..4);
            continue;
        }
        if buf.len() < 7 + len {
            return out;
        }
        let packet: Vec<u8> = buf.drain(..7 + len).collect();
        let id = packet[4];
        let body_end = packet.len() - 2;
        let crc = u16::from_le_bytes([packet[body_end], packet[body_end + 1]]);
        let mut t = table.lock().unwrap_or_else(|e| e.into_inner());
        let my_id = t.id();
        if id != my_id && id != 0xFE {
            continue;
        }
        if calculate_checksum(0, &packet[..body_end]) != crc {
            if id == my_id {
                out.extend(status_packet(my_id, ERR_CRC, &[]));
            }
            continue;
        }
        let body = unstuff(&packet[7..body_end]);
        let (instruction, params) = (body[0], &body[1..]);
        let reply = t.execute(instruction, params);
        // Broadcast: only Ping answers.
        if id == 0xFE && instruction != 0x01 {
            continue;
        }
        if let Some((err, p)) = reply {
            out.extend(status_packet(my_id, err, &p));
        }
    }
}

/// A running emulator on a pseudo-terminal.
pub struct Emulator {
    /// The table shared with the simulated servo.
    pub table: Arc<Mutex<ControlTable>>,
    slave_path: PathBuf,
    link: Option<PathBuf>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    _slave: OwnedFd,
}

impl std::fmt::Debug for Emulator {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Emulator")
            .field("slave_path", &self.slave_path)
            .finish()
    }
}

impl Emulator {
    /// Open a pseudo-terminal (raw mode) and serve `table` on it; `link` puts a symlink to the
    /// terminal's path there (replacing an existing symlink, never a regular file).
    pub fn start(table: ControlTable, link: Option<&Path>) -> std::io::Result<Self> {
        use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
        let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY | OpenptFlags::CLOEXEC)?;
        grantpt(&master)?;
        unlockpt(&master)?;
        let name = ptsname(&master, Vec::new())?;
        let slave_path = PathBuf::from(OsStr::from_bytes(name.as_bytes()));
        // Keep the slave open (a master whose slave is closed reads EIO) and put it in raw mode,
        // so the terminal neither echoes nor translates bytes before a client opens it.
        let slave = rustix::fs::open(
            &slave_path,
            rustix::fs::OFlags::RDWR | rustix::fs::OFlags::NOCTTY | rustix::fs::OFlags::CLOEXEC,
            rustix::fs::Mode::empty(),
        )?;
        let mut tio = rustix::termios::tcgetattr(&slave)?;
        tio.make_raw();
        rustix::termios::tcsetattr(&slave, rustix::termios::OptionalActions::Now, &tio)?;
        if let Some(l) = link {
            if let Ok(m) = std::fs::symlink_metadata(l) {
                if m.file_type().is_symlink() {
                    std::fs::remove_file(l)?;
                } else {
                    return Err(std::io::Error::new(
                        std::io::ErrorKind::AlreadyExists,
                        format!("`{}` exists and is not a symlink", l.display()),
                    ));
                }
            }
            std::os::unix::fs::symlink(&slave_path, l)?;
        }
        let table = Arc::new(Mutex::new(table));
        let stop = Arc::new(AtomicBool::new(false));
        let (t2, s2) = (table.clone(), stop.clone());
        let thread = std::thread::Builder::new()
            .name("dxl-emulator".into())
            .spawn(move || serve(master, &t2, &s2))?;
        Ok(Self {
            table,
            slave_path,
            link: link.map(Path::to_path_buf),
            stop,
            thread: Some(thread),
            _slave: slave,
        })
    }

    /// The terminal's path (`/dev/pts/N`).
    pub fn path(&self) -> &Path {
        &self.slave_path
    }
}

fn serve(master: OwnedFd, table: &Mutex<ControlTable>, stop: &AtomicBool) {
    use rustix::event::{PollFd, PollFlags, poll};
    let mut buf = Vec::with_capacity(512);
    let mut chunk = [0u8; 256];
    let timeout = rustix::event::Timespec {
        tv_sec: 0,
        tv_nsec: 50_000_000,
    };
    while !stop.load(Ordering::Relaxed) {
        let mut fds = [PollFd::new(&master, PollFlags::IN)];
        match poll(&mut fds, Some(&timeout)) {
            Ok(0) => continue,
            Ok(_) => {}
            Err(rustix::io::Errno::INTR) => continue,
            Err(_) => return,
        }
        match rustix::io::read(&master, &mut chunk) {
            Ok(0) => continue,
            Ok(n) => {
                buf.extend_from_slice(&chunk[..n]);
                let reply = process(&mut buf, table);
                let mut rest = &reply[..];
                while !rest.is_empty() {
                    match rustix::io::write(&master, rest) {
                        Ok(k) => rest = &rest[k..],
                        Err(rustix::io::Errno::INTR) | Err(rustix::io::Errno::AGAIN) => {}
                        Err(_) => return,
                    }
                }
            }
            Err(rustix::io::Errno::INTR)
            | Err(rustix::io::Errno::AGAIN)
            | Err(rustix::io::Errno::IO) => {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            Err(_) => return,
        }
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
        if let Some(l) = &self.link
            && std::fs::symlink_metadata(l).is_ok_and(|m| m.file_type().is_symlink())
        {
            let _ = std::fs::remove_file(l);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamixel::Screwdriver;

    #[test]
    fn stuffing_round_trips_and_matches_the_protocol_example() {
        let raw = [0x01, 0xFF, 0xFF, 0xFD, 0x02];
        let s = stuff(&raw);
        assert_eq!(s, [0x01, 0xFF, 0xFF, 0xFD, 0xFD, 0x02]);
        assert_eq!(unstuff(&s), raw);
    }

    #[test]
    fn ping_status_packet_matches_the_e_manual_example() {
        // ROBOTIS e-Manual, Protocol 2.0, Ping example: ID 1, model 1030 (0x0406), firmware
        // 0x26: FF FF FD 00 01 07 00 55 00 06 04 26 65 5D.
        let p = status_packet(1, 0, &[0x06, 0x04, 0x26]);
        assert_eq!(
            p,
            [
                0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x07, 0x00, 0x55, 0x00, 0x06, 0x04, 0x26, 0x65, 0x5D
            ]
        );
    }

    #[test]
    fn driver_and_emulator_agree_over_a_pseudo_terminal() {
        let emu = Emulator::start(ControlTable::new(3), None).unwrap();
        let mut s = Screwdriver::open(emu.path(), 1_000_000, 3, 0.3, 1.25).unwrap();
        {
            let t = emu.table.lock().unwrap();
            assert_eq!(t.get(reg::OPERATING_MODE, 1), 5);
            assert_eq!(t.get(reg::CURRENT_LIMIT, 2), 111);
            assert_eq!(t.get(reg::TORQUE_ENABLE, 1), 0);
        }
        s.command(&ServoCommand {
            enabled: true,
            velocity: 1.25,
            current_limit: 0.3,
        })
        .unwrap();
        {
            let t = emu.table.lock().unwrap();
            assert_eq!(t.get(reg::TORQUE_ENABLE, 1), 1);
            assert_eq!(t.get(reg::GOAL_CURRENT, 2), 111);
            assert_eq!(t.get(reg::PROFILE_VELOCITY, 4), 52);
            let cmd = t.servo_command(0.0);
            assert!(
                cmd.enabled && (cmd.velocity - 52.0 * dynamixel::VELOCITY_UNIT_RAD_S).abs() < 1e-9
            );
            assert!((cmd.current_limit - 111.0 * 2.69e-3).abs() < 1e-9);
        }
        emu.table.lock().unwrap().set_present(
            &ServoFeedback {
                current: 0.25,
                position: 1.0,
            },
            1.2,
        );
        let fb = s.read().unwrap();
        // The first read is the driver's zero.
        assert!((fb.current - 93.0 * 2.69e-3).abs() < 1e-9);
        assert_eq!(fb.position, 0.0);
        emu.table.lock().unwrap().set_present(
            &ServoFeedback {
                current: 0.25,
                position: 2.0,
            },
            1.2,
        );
        assert!((s.read().unwrap().position - 1.0).abs() < 2e-3);
        drop(s);
        // Dropping the driver switched the torque off.
        assert_eq!(emu.table.lock().unwrap().get(reg::TORQUE_ENABLE, 1), 0);
    }

    #[test]
    fn eeprom_is_refused_with_the_torque_on_and_bad_crc_is_reported() {
        let table = Mutex::new(ControlTable::new(1));
        table.lock().unwrap().set(reg::TORQUE_ENABLE, 1, 1);
        // Write Operating Mode = 1 to ID 1.
        let mut pkt = vec![
            0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x06, 0x00, 0x03, 0x0B, 0x00, 0x01,
        ];
        let crc = calculate_checksum(0, &pkt);
        pkt.extend_from_slice(&crc.to_le_bytes());
        let mut buf = pkt.clone();
        let reply = process(&mut buf, &table);
        assert_eq!(reply[8], ERR_ACCESS);
        assert_eq!(table.lock().unwrap().get(reg::OPERATING_MODE, 1), 3);
        let mut bad = pkt.clone();
        *bad.last_mut().unwrap() ^= 0xFF;
        let reply = process(&mut bad, &table);
        assert_eq!(reply[8], ERR_CRC);
        // Garbage before a packet is skipped.
        let mut buf = vec![0x00, 0x12, 0xFF];
        table.lock().unwrap().set(reg::TORQUE_ENABLE, 1, 0);
        buf.extend_from_slice(&pkt);
        let reply = process(&mut buf, &table);
        assert_eq!(reply[8], 0);
        assert_eq!(table.lock().unwrap().get(reg::OPERATING_MODE, 1), 1);
    }
}
