//! Real-time scheduling for the runtime on the ground computer, as PX4 runs its own tasks on
//! Linux: `SCHED_FIFO` at a fixed priority, with every page locked in memory so that no control
//! period waits for a page fault.
//!
//! Call [`make_realtime`] first thing, before any thread starts: the threads created afterwards
//! (the DDS stack's, the readers', the servo's) inherit the policy and priority.

/// Highest `SCHED_FIFO` priority Linux accepts.
pub const MAX_PRIORITY: i32 = 99;

/// Switch the calling thread (and every thread it creates from now on) to `SCHED_FIFO` at
/// `priority` (1..=99) and lock all current and future pages in memory.
///
/// Needs root, `CAP_SYS_NICE` (and `CAP_IPC_LOCK` for the locking) or an `rtprio` and `memlock`
/// limit (`/etc/security/limits.conf`). Nothing is changed when it fails.
pub fn make_realtime(priority: i32) -> Result<(), String> {
    if !(1..=MAX_PRIORITY).contains(&priority) {
        return Err(format!(
            "real-time priority {priority} is outside 1..={MAX_PRIORITY}"
        ));
    }
    #[cfg(target_os = "linux")]
    {
        let param = libc::sched_param {
            sched_priority: priority,
        };
        // SAFETY: `param` is a valid sched_param that outlives the call; pid 0 is this thread.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
            let e = std::io::Error::last_os_error();
            return Err(format!(
                "cannot switch to SCHED_FIFO priority {priority} ({e}): run as root, or give the \
                 user CAP_SYS_NICE or an rtprio limit (/etc/security/limits.conf)"
            ));
        }
        // SAFETY: mlockall takes flags only.
        if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
            let e = std::io::Error::last_os_error();
            let back = libc::sched_param { sched_priority: 0 };
            // SAFETY: as above; back to the default policy, so a refusal changes nothing.
            unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &back) };
            return Err(format!(
                "cannot lock the runtime's memory ({e}): run as root, or give the user \
                 CAP_IPC_LOCK or a memlock limit (/etc/security/limits.conf)"
            ));
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    {
        Err("real-time scheduling is implemented for Linux only".into())
    }
}

/// Keep the calling thread (and every thread it creates from now on) on CPU `cpu` alone, so that
/// other work can be kept off it (`taskset` the rest elsewhere, or boot with `isolcpus`).
pub fn pin_to_cpu(cpu: usize) -> Result<(), String> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sysconf only reads a system constant.
        let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
        if online > 0 && cpu >= online as usize {
            return Err(format!(
                "CPU {cpu} does not exist (this machine has CPUs 0-{})",
                online - 1
            ));
        }
        if cpu >= libc::CPU_SETSIZE as usize {
            return Err(format!("CPU {cpu} is beyond the CPU set"));
        }
        // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET writes inside it (bounds checked
        // above); sched_setaffinity reads `size_of` bytes of it for this thread (pid 0).
        let r = unsafe {
            let mut set: libc::cpu_set_t = core::mem::zeroed();
            libc::CPU_SET(cpu, &mut set);
            libc::sched_setaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &set)
        };
        if r != 0 {
            let e = std::io::Error::last_os_error();
            return Err(format!("cannot keep the runtime on CPU {cpu} ({e})"));
        }
        Ok(())
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = cpu;
        Err("CPU pinning is implemented for Linux only".into())
    }
}

/// The CPUs the calling thread may run on (Linux), e.g. for a test.
#[cfg(target_os = "linux")]
pub fn current_cpus() -> std::vec::Vec<usize> {
    // SAFETY: a zeroed cpu_set_t is valid; sched_getaffinity fills it for this thread; CPU_ISSET
    // reads inside it.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        if libc::sched_getaffinity(0, core::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return std::vec::Vec::new();
        }
        (0..libc::CPU_SETSIZE as usize)
            .filter(|&c| libc::CPU_ISSET(c, &set))
            .collect()
    }
}

/// The calling thread's scheduling policy and priority (Linux), e.g. for a test.
#[cfg(target_os = "linux")]
pub fn current_policy() -> (i32, i32) {
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: both calls only read this thread's scheduling state into `param`.
    let policy = unsafe { libc::sched_getscheduler(0) };
    unsafe { libc::sched_getparam(0, &mut param) };
    (policy, param.sched_priority)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn out_of_range_priority_is_refused_and_nothing_changes() {
        for p in [0, -1, 100] {
            let e = make_realtime(p).unwrap_err();
            assert!(e.contains("outside 1..=99"), "{e}");
        }
        #[cfg(target_os = "linux")]
        assert_eq!(current_policy().0, libc::SCHED_OTHER);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn pinning_keeps_this_thread_and_its_children_on_one_cpu() {
        let r = std::thread::spawn(|| {
            pin_to_cpu(0)?;
            let child = std::thread::spawn(current_cpus).join().unwrap();
            Ok::<_, String>((current_cpus(), child))
        })
        .join()
        .unwrap();
        assert_eq!(r, Ok((vec![0], vec![0])));
        let e = std::thread::spawn(|| pin_to_cpu(100_000)).join().unwrap();
        assert!(e.unwrap_err().contains("does not exist"));
    }

    /// On a thread of its own, so that the test harness's threads keep their policy.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_thread_created_after_the_switch_inherits_it() {
        let r = std::thread::spawn(|| {
            make_realtime(10)?;
            let child = std::thread::spawn(current_policy).join().unwrap();
            Ok::<_, String>((current_policy(), child))
        })
        .join()
        .unwrap();
        match r {
            Ok((me, child)) => {
                assert_eq!(me, (libc::SCHED_FIFO, 10));
                assert_eq!(child, (libc::SCHED_FIFO, 10));
            }
            // Without the privilege the refusal names what is missing.
            Err(e) => assert!(
                e.contains("CAP_SYS_NICE") || e.contains("CAP_IPC_LOCK"),
                "{e}"
            ),
        }
    }
}
