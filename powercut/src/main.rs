//! `powercut ROOT MOUNT`: mounts [`powercut::PowerCut`] over directory ROOT
//! at MOUNT and serves it until killed (SIGKILL is the power cut) or
//! unmounted. Needs root (it mounts on `/dev/fuse` itself).

use anyhow::{Context, Result};
use std::path::PathBuf;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [root, mount] = args.as_slice() else {
        anyhow::bail!(
            "usage: powercut ROOT MOUNT (ROOT: the directory kept; MOUNT: where it is seen)"
        );
    };
    let (root, mount) = (PathBuf::from(root), PathBuf::from(mount));
    let fs = powercut::PowerCut::new(&root)
        .with_context(|| format!("cannot keep {}", root.display()))?;
    let mut config = fuser::Config::default();
    config.mount_options = vec![
        fuser::MountOption::FSName("powercut".into()),
        fuser::MountOption::RW,
    ];
    eprintln!(
        "powercut: {} mounted at {}",
        root.display(),
        mount.display()
    );
    fuser::mount(fs, &mount, &config).with_context(|| {
        format!(
            "cannot mount at {} (root and /dev/fuse are needed)",
            mount.display()
        )
    })
}
