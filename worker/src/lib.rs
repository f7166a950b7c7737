//! The worker side of evoctf's protocol, as a library: the `worker` binary
//! runs it, and the coordinator runs it for its local workers (through the
//! same gRPC path).

pub mod client;
pub mod games;
pub mod metrics;
pub mod stream;

/// The name a worker gives itself when `--name` says none: the host's name
/// as the kernel holds it (the file is `/proc/sys/kernel/hostname` on
/// Linux; a shell does not export `$HOSTNAME`, so outside a container the
/// variable is seldom set), else `$HOSTNAME`, else `worker-<pid>`. A name
/// the protocol would refuse is passed over.
pub fn default_name(hostname_file: &std::path::Path) -> String {
    let usable = |n: String| {
        let n = n.trim().to_owned();
        (proto::worker_name_problem(&n).is_none()).then_some(n)
    };
    std::fs::read_to_string(hostname_file)
        .ok()
        .and_then(usable)
        .or_else(|| std::env::var("HOSTNAME").ok().and_then(usable))
        .unwrap_or_else(|| format!("worker-{}", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::default_name;

    #[test]
    fn the_default_name_is_the_kernels_host_name() {
        let dir = std::env::temp_dir().join(format!("evoctf-name-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("hostname");
        std::fs::write(&file, "lab-node-7\n").unwrap();
        assert_eq!(default_name(&file), "lab-node-7");
        // A name the protocol refuses (empty here) is passed over.
        std::fs::write(&file, "\n").unwrap();
        assert_ne!(default_name(&file), "");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn this_hosts_name_is_read() {
        let kernel = std::fs::read_to_string("/proc/sys/kernel/hostname");
        if let Ok(host) = kernel {
            let host = host.trim();
            if proto::worker_name_problem(host).is_none() {
                assert_eq!(
                    default_name(std::path::Path::new("/proc/sys/kernel/hostname")),
                    host
                );
            }
        }
    }
}
