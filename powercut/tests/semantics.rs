//! What a power cut keeps: names at once, data only once fsynced. Needs
//! root and /dev/fuse (ignored otherwise; CI runs it with `--ignored`).

use powercut::Mounted;
use std::io::Write;
use std::os::unix::fs::FileExt;

fn mount(dir: &std::path::Path) -> Mounted {
    Mounted::start(
        std::path::Path::new(env!("CARGO_BIN_EXE_powercut")),
        &dir.join("disk"),
        &dir.join("mnt"),
        &dir.join("powercut.log"),
    )
    .expect("powercut mounts (root and /dev/fuse are needed)")
}

#[test]
#[ignore = "needs root and /dev/fuse; run with --ignored"]
fn a_power_cut_keeps_names_and_synced_data_and_loses_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    let mut fs = mount(dir.path());
    let mnt = fs.path().to_path_buf();
    let at = |name: &str| mnt.join(name);
    let disk = dir.path().join("disk");

    // Written, never synced.
    std::fs::write(at("unsynced"), b"lost").unwrap();
    // Written and synced, then more written.
    let mut f = std::fs::File::create(at("synced")).unwrap();
    f.write_all(b"kept").unwrap();
    f.sync_all().unwrap();
    f.write_all(b" and lost").unwrap();
    // Overwritten in the middle after a sync, and truncated: neither kept.
    let g = std::fs::File::create(at("pages")).unwrap();
    let page: Vec<u8> = (0..3 * 4096).map(|i| (i % 251) as u8).collect();
    g.write_all_at(&page, 0).unwrap();
    g.sync_data().unwrap();
    g.write_all_at(b"XXXX", 5000).unwrap();
    g.set_len(4096).unwrap();
    drop((f, g));
    // Names: a rename and an unlink are kept at once.
    std::fs::write(at("old"), b"x").unwrap();
    std::fs::File::open(at("old")).unwrap().sync_all().unwrap();
    std::fs::rename(at("old"), at("new")).unwrap();
    std::fs::write(at("gone"), b"y").unwrap();
    std::fs::remove_file(at("gone")).unwrap();
    // Through the mount, everything is there before the cut.
    assert_eq!(std::fs::read(at("synced")).unwrap(), b"kept and lost");
    assert_eq!(std::fs::read(at("pages")).unwrap().len(), 4096);

    fs.cut().unwrap();
    assert_eq!(
        std::fs::read(disk.join("unsynced")).unwrap(),
        b"",
        "a name, no data"
    );
    assert_eq!(std::fs::read(disk.join("synced")).unwrap(), b"kept");
    assert_eq!(
        std::fs::read(disk.join("pages")).unwrap(),
        page,
        "the synced pages"
    );
    assert_eq!(std::fs::read(disk.join("new")).unwrap(), b"x");
    assert!(!disk.join("old").exists() && !disk.join("gone").exists());

    // Power back: the mount shows what the disk kept.
    fs.restart().unwrap();
    assert_eq!(std::fs::read(at("synced")).unwrap(), b"kept");
    assert_eq!(std::fs::read(at("pages")).unwrap(), page);
    let mut names: Vec<String> = std::fs::read_dir(&mnt)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(names, ["new", "pages", "synced", "unsynced"]);
    // And a sync after the restart is kept by the next cut.
    std::fs::OpenOptions::new()
        .append(true)
        .open(at("synced"))
        .and_then(|mut f| f.write_all(b"!").and_then(|()| f.sync_all()))
        .unwrap();
    fs.cut().unwrap();
    assert_eq!(std::fs::read(disk.join("synced")).unwrap(), b"kept!");
    assert_eq!(fs.cuts, 2);
}
