//! A FUSE file system over one directory that keeps every write in memory
//! until its file is fsynced, as LazyFS does (Jepsen's tool for power-loss
//! tests): killing the file system's process is a power cut, and what is
//! left in the directory is what a disk would hold after one.
//!
//! - **Data** (`write`, a truncation) goes to memory and reaches the
//!   directory only at `fsync`/`fdatasync` of that file: the dirty pages
//!   are written and the file is given its length, then synced.
//! - **Names** (creating, unlinking, renaming a file) go to the directory at
//!   once, as LazyFS does: a power cut keeps them. Closing a file syncs
//!   nothing.
//! - The directory is flat: files only (SQLite's database, `-wal`, `-shm`
//!   and `-journal` live side by side), no subdirectories, no links.
//!
//! Locks are left to the kernel (which handles POSIX locks locally when a
//! FUSE file system does not). `powercut ROOT MOUNT` mounts it (as root, on
//! `/dev/fuse`); the e2e tests SIGKILL it to cut the power, unmount the dead
//! mount and start it again on the same directory.

use fuser::{
    Errno, FileAttr, FileHandle, FileType, Filesystem, FopenFlags, Generation, INodeNo, LockOwner,
    OpenFlags, ReplyAttr, ReplyCreate, ReplyData, ReplyDirectory, ReplyEmpty, ReplyEntry,
    ReplyOpen, ReplyWrite, Request, TimeOrNow, WriteFlags,
};
use std::collections::{BTreeSet, HashMap};
use std::ffi::{OsStr, OsString};
use std::io::Read;
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Pages of this size are what a sync writes back.
const PAGE: u64 = 4096;

/// How long the kernel may keep what it was told of a file.
const TTL: Duration = Duration::from_secs(1);

/// The file system: the directory it keeps, and the files' state.
#[derive(Debug)]
pub struct PowerCut {
    root: PathBuf,
    state: Mutex<State>,
}

#[derive(Debug, Default)]
struct State {
    /// The inode of each name in the directory that was looked up.
    names: HashMap<OsString, u64>,
    nodes: HashMap<u64, Node>,
    next_ino: u64,
    next_fh: u64,
}

/// A file as its readers see it: its whole content, and what of it the
/// directory does not have yet.
#[derive(Debug)]
struct Node {
    /// Its name in the directory; `None` once unlinked (open handles keep
    /// reading it).
    name: Option<OsString>,
    data: Vec<u8>,
    /// Pages written since the last sync.
    dirty: BTreeSet<u64>,
    /// The length changed since the last sync.
    resized: bool,
    perm: u16,
    mtime: SystemTime,
}

/// The error code of `e`, as the kernel is to pass it on.
fn errno(e: &std::io::Error) -> Errno {
    e.raw_os_error().map_or(Errno::EIO, Errno::from_i32)
}

impl PowerCut {
    /// The file system over directory `root`, which must exist.
    pub fn new(root: &Path) -> std::io::Result<PowerCut> {
        if !root.is_dir() {
            return Err(std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!("{} is not a directory", root.display()),
            ));
        }
        Ok(PowerCut {
            root: root.to_path_buf(),
            state: Mutex::new(State {
                next_ino: 2,
                next_fh: 1,
                ..State::default()
            }),
        })
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn path(&self, name: &OsStr) -> PathBuf {
        self.root.join(name)
    }

    fn root_attr() -> FileAttr {
        FileAttr {
            ino: INodeNo::ROOT,
            size: 0,
            blocks: 0,
            atime: UNIX_EPOCH,
            mtime: UNIX_EPOCH,
            ctime: UNIX_EPOCH,
            crtime: UNIX_EPOCH,
            kind: FileType::Directory,
            perm: 0o755,
            nlink: 2,
            uid: 0,
            gid: 0,
            rdev: 0,
            flags: 0,
            blksize: PAGE as u32,
        }
    }

    /// The inode of `name`, read from the directory the first time.
    fn load(&self, s: &mut State, name: &OsStr) -> Result<u64, Errno> {
        if let Some(ino) = s.names.get(name) {
            return Ok(*ino);
        }
        let path = self.path(name);
        let meta = std::fs::metadata(&path).map_err(|e| errno(&e))?;
        if !meta.is_file() {
            return Err(Errno::ENOENT);
        }
        let mut data = Vec::with_capacity(meta.len() as usize);
        std::fs::File::open(&path)
            .and_then(|mut f| f.read_to_end(&mut data))
            .map_err(|e| errno(&e))?;
        use std::os::unix::fs::PermissionsExt;
        let node = Node {
            name: Some(name.to_os_string()),
            data,
            dirty: BTreeSet::new(),
            resized: false,
            perm: (meta.permissions().mode() & 0o7777) as u16,
            mtime: meta.modified().unwrap_or(UNIX_EPOCH),
        };
        Ok(Self::add(s, node))
    }

    fn add(s: &mut State, node: Node) -> u64 {
        let ino = s.next_ino;
        s.next_ino += 1;
        if let Some(name) = &node.name {
            s.names.insert(name.clone(), ino);
        }
        s.nodes.insert(ino, node);
        ino
    }

    fn attr(ino: u64, n: &Node) -> FileAttr {
        let size = n.data.len() as u64;
        FileAttr {
            ino: INodeNo(ino),
            size,
            blocks: size.div_ceil(512),
            atime: n.mtime,
            mtime: n.mtime,
            ctime: n.mtime,
            crtime: n.mtime,
            kind: FileType::RegularFile,
            perm: n.perm,
            nlink: u32::from(n.name.is_some()),
            uid: 0,
            gid: 0,
            rdev: 0,
            flags: 0,
            blksize: PAGE as u32,
        }
    }

    /// Writes node `ino`'s dirty pages and length to the directory, and
    /// syncs the file: from now on a power cut keeps them.
    fn sync(&self, s: &mut State, ino: u64) -> Result<(), Errno> {
        let n = s.nodes.get_mut(&ino).ok_or(Errno::ENOENT)?;
        let Some(name) = n.name.clone() else {
            // Unlinked: nothing of it survives anyway.
            n.dirty.clear();
            return Ok(());
        };
        if n.dirty.is_empty() && !n.resized {
            return Ok(());
        }
        let file = std::fs::OpenOptions::new()
            .write(true)
            .open(self.path(&name))
            .map_err(|e| errno(&e))?;
        let len = n.data.len() as u64;
        for page in std::mem::take(&mut n.dirty) {
            let start = page * PAGE;
            if start >= len {
                continue;
            }
            let end = (start + PAGE).min(len);
            file.write_all_at(&n.data[start as usize..end as usize], start)
                .map_err(|e| errno(&e))?;
        }
        file.set_len(len).map_err(|e| errno(&e))?;
        file.sync_all().map_err(|e| errno(&e))?;
        n.resized = false;
        Ok(())
    }
}

/// The pages `[offset, offset + len)` touches.
fn pages(offset: u64, len: u64) -> std::ops::Range<u64> {
    if len == 0 {
        return 0..0;
    }
    offset / PAGE..(offset + len).div_ceil(PAGE)
}

impl Filesystem for PowerCut {
    fn lookup(&self, _req: &Request, parent: INodeNo, name: &OsStr, reply: ReplyEntry) {
        if parent != INodeNo::ROOT {
            return reply.error(Errno::ENOENT);
        }
        let mut s = self.lock();
        match self.load(&mut s, name) {
            Ok(ino) => reply.entry(&TTL, &Self::attr(ino, &s.nodes[&ino]), Generation(0)),
            Err(e) => reply.error(e),
        }
    }

    fn getattr(&self, _req: &Request, ino: INodeNo, _fh: Option<FileHandle>, reply: ReplyAttr) {
        if ino == INodeNo::ROOT {
            return reply.attr(&TTL, &Self::root_attr());
        }
        let s = self.lock();
        match s.nodes.get(&ino.0) {
            Some(n) => reply.attr(&TTL, &Self::attr(ino.0, n)),
            None => reply.error(Errno::ENOENT),
        }
    }

    fn setattr(
        &self,
        _req: &Request,
        ino: INodeNo,
        mode: Option<u32>,
        _uid: Option<u32>,
        _gid: Option<u32>,
        size: Option<u64>,
        _atime: Option<TimeOrNow>,
        mtime: Option<TimeOrNow>,
        _ctime: Option<SystemTime>,
        _fh: Option<FileHandle>,
        _crtime: Option<SystemTime>,
        _chgtime: Option<SystemTime>,
        _bkuptime: Option<SystemTime>,
        _flags: Option<fuser::BsdFileFlags>,
        _kill_suid_gid: bool,
        reply: ReplyAttr,
    ) {
        let mut s = self.lock();
        let Some(n) = s.nodes.get_mut(&ino.0) else {
            return reply.error(Errno::ENOENT);
        };
        if let Some(size) = size {
            // A truncation is data: it reaches the directory at a sync.
            let old = n.data.len() as u64;
            n.data.resize(size as usize, 0);
            // Grown: the new zeros are written (the disk may hold older
            // bytes there).
            n.dirty.extend(pages(old, size.saturating_sub(old)));
            n.dirty.retain(|p| p * PAGE < size);
            if size % PAGE != 0 {
                // The last page's tail is zero now.
                n.dirty.insert(size / PAGE);
            }
            n.resized = true;
            n.mtime = SystemTime::now();
        }
        if let Some(mode) = mode {
            n.perm = (mode & 0o7777) as u16;
        }
        if let Some(t) = mtime {
            n.mtime = match t {
                TimeOrNow::SpecificTime(t) => t,
                TimeOrNow::Now => SystemTime::now(),
            };
        }
        reply.attr(&TTL, &Self::attr(ino.0, n));
    }

    fn create(
        &self,
        _req: &Request,
        parent: INodeNo,
        name: &OsStr,
        mode: u32,
        umask: u32,
        flags: i32,
        _kill_suid_gid: bool,
        _owner: fuser::Owner,
        reply: ReplyCreate,
    ) {
        if parent != INodeNo::ROOT {
            return reply.error(Errno::ENOENT);
        }
        let mut s = self.lock();
        let exclusive = flags & libc::O_EXCL != 0;
        if let Ok(ino) = self.load(&mut s, name) {
            if exclusive {
                return reply.error(Errno::EEXIST);
            }
            let fh = s.next_fh;
            s.next_fh += 1;
            return reply.created(
                &TTL,
                &Self::attr(ino, &s.nodes[&ino]),
                Generation(0),
                FileHandle(fh),
                FopenFlags::empty(),
            );
        }
        // A new name reaches the directory at once (as an empty file).
        use std::os::unix::fs::OpenOptionsExt;
        let made = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(mode & !umask & 0o7777)
            .open(self.path(name))
            .and_then(|f| f.sync_all());
        if let Err(e) = made {
            return reply.error(errno(&e));
        }
        let node = Node {
            name: Some(name.to_os_string()),
            data: Vec::new(),
            dirty: BTreeSet::new(),
            resized: false,
            perm: (mode & !umask & 0o7777) as u16,
            mtime: SystemTime::now(),
        };
        let ino = Self::add(&mut s, node);
        let fh = s.next_fh;
        s.next_fh += 1;
        reply.created(
            &TTL,
            &Self::attr(ino, &s.nodes[&ino]),
            Generation(0),
            FileHandle(fh),
            FopenFlags::empty(),
        );
    }

    fn open(
        &self,
        _req: &Request,
        ino: INodeNo,
        flags: OpenFlags,
        _kill_suid_gid: bool,
        reply: ReplyOpen,
    ) {
        let mut s = self.lock();
        let truncate = flags.0 & libc::O_TRUNC != 0;
        let Some(n) = s.nodes.get_mut(&ino.0) else {
            return reply.error(Errno::ENOENT);
        };
        if truncate {
            n.data.clear();
            n.dirty.clear();
            n.resized = true;
        }
        let fh = s.next_fh;
        s.next_fh += 1;
        reply.opened(FileHandle(fh), FopenFlags::empty());
    }

    fn read(
        &self,
        _req: &Request,
        ino: INodeNo,
        _fh: FileHandle,
        offset: u64,
        size: u32,
        _flags: OpenFlags,
        _lock_owner: Option<LockOwner>,
        reply: ReplyData,
    ) {
        let s = self.lock();
        let Some(n) = s.nodes.get(&ino.0) else {
            return reply.error(Errno::ENOENT);
        };
        let len = n.data.len() as u64;
        let start = offset.min(len) as usize;
        let end = (offset.saturating_add(u64::from(size))).min(len) as usize;
        reply.data(&n.data[start..end]);
    }

    fn write(
        &self,
        _req: &Request,
        ino: INodeNo,
        _fh: FileHandle,
        offset: u64,
        data: &[u8],
        _write_flags: WriteFlags,
        _flags: OpenFlags,
        _lock_owner: Option<LockOwner>,
        reply: ReplyWrite,
    ) {
        let mut s = self.lock();
        let Some(n) = s.nodes.get_mut(&ino.0) else {
            return reply.error(Errno::ENOENT);
        };
        let end = offset as usize + data.len();
        let old = n.data.len() as u64;
        if end > n.data.len() {
            n.data.resize(end, 0);
            n.resized = true;
            // The gap's zeros too: the disk may still hold older bytes there.
            n.dirty.extend(pages(old, offset.saturating_sub(old)));
        }
        n.data[offset as usize..end].copy_from_slice(data);
        n.dirty.extend(pages(offset, data.len() as u64));
        n.mtime = SystemTime::now();
        reply.written(data.len() as u32);
    }

    fn flush(
        &self,
        _req: &Request,
        _ino: INodeNo,
        _fh: FileHandle,
        _lock_owner: LockOwner,
        reply: ReplyEmpty,
    ) {
        // Closing a file makes nothing durable.
        reply.ok();
    }

    fn release(
        &self,
        _req: &Request,
        _ino: INodeNo,
        _fh: FileHandle,
        _flags: OpenFlags,
        _lock_owner: Option<LockOwner>,
        _flush: bool,
        reply: ReplyEmpty,
    ) {
        reply.ok();
    }

    fn fsync(
        &self,
        _req: &Request,
        ino: INodeNo,
        _fh: FileHandle,
        _datasync: bool,
        reply: ReplyEmpty,
    ) {
        let mut s = self.lock();
        match self.sync(&mut s, ino.0) {
            Ok(()) => reply.ok(),
            Err(e) => reply.error(e),
        }
    }

    fn fsyncdir(
        &self,
        _req: &Request,
        _ino: INodeNo,
        _fh: FileHandle,
        _datasync: bool,
        reply: ReplyEmpty,
    ) {
        // Names are durable as soon as they change.
        reply.ok();
    }

    fn unlink(&self, _req: &Request, parent: INodeNo, name: &OsStr, reply: ReplyEmpty) {
        if parent != INodeNo::ROOT {
            return reply.error(Errno::ENOENT);
        }
        let mut s = self.lock();
        if let Err(e) = std::fs::remove_file(self.path(name)) {
            return reply.error(errno(&e));
        }
        if let Some(ino) = s.names.remove(name)
            && let Some(n) = s.nodes.get_mut(&ino)
        {
            n.name = None;
        }
        reply.ok();
    }

    fn rename(
        &self,
        _req: &Request,
        parent: INodeNo,
        name: &OsStr,
        newparent: INodeNo,
        newname: &OsStr,
        _flags: fuser::RenameFlags,
        _owner: Option<fuser::Owner>,
        reply: ReplyEmpty,
    ) {
        if parent != INodeNo::ROOT || newparent != INodeNo::ROOT {
            return reply.error(Errno::ENOENT);
        }
        let mut s = self.lock();
        // Its pending writes go with it: write them under the old name
        // first would make them durable, which a rename does not.
        if let Err(e) = std::fs::rename(self.path(name), self.path(newname)) {
            return reply.error(errno(&e));
        }
        if let Some(old) = s.names.remove(newname)
            && let Some(n) = s.nodes.get_mut(&old)
        {
            n.name = None;
        }
        if let Some(ino) = s.names.remove(name) {
            if let Some(n) = s.nodes.get_mut(&ino) {
                n.name = Some(newname.to_os_string());
            }
            s.names.insert(newname.to_os_string(), ino);
        }
        reply.ok();
    }

    fn readdir(
        &self,
        _req: &Request,
        ino: INodeNo,
        _fh: FileHandle,
        offset: u64,
        mut reply: ReplyDirectory,
    ) {
        if ino != INodeNo::ROOT {
            return reply.error(Errno::ENOTDIR);
        }
        let mut s = self.lock();
        let listed = match std::fs::read_dir(&self.root) {
            Ok(l) => l,
            Err(e) => return reply.error(errno(&e)),
        };
        let mut entries: Vec<(u64, FileType, OsString)> = vec![
            (1, FileType::Directory, ".".into()),
            (1, FileType::Directory, "..".into()),
        ];
        let mut names: Vec<OsString> = listed
            .filter_map(|e| e.ok())
            .map(|e| e.file_name())
            .collect();
        names.sort();
        for name in names {
            if let Ok(ino) = self.load(&mut s, &name) {
                entries.push((ino, FileType::RegularFile, name));
            }
        }
        for (i, (ino, kind, name)) in entries.into_iter().enumerate().skip(offset as usize) {
            if reply.add(INodeNo(ino), (i + 1) as u64, kind, &name) {
                break;
            }
        }
        reply.ok();
    }

    fn mkdir(
        &self,
        _req: &Request,
        _parent: INodeNo,
        _name: &OsStr,
        _mode: u32,
        _umask: u32,
        _owner: fuser::Owner,
        reply: ReplyEntry,
    ) {
        // The directory is flat (see the crate's documentation).
        reply.error(Errno::EPERM);
    }

    fn forget(&self, _req: &Request, ino: INodeNo, _nlookup: u64) {
        // An unlinked file nobody holds is gone.
        let mut s = self.lock();
        if s.nodes.get(&ino.0).is_some_and(|n| n.name.is_none()) {
            s.nodes.remove(&ino.0);
        }
    }
}

/// A [`PowerCut`] file system served by a `powercut` process, for tests:
/// started, cut (the process SIGKILLed and its dead mount detached) and
/// started again on the same directory.
#[derive(Debug)]
pub struct Mounted {
    binary: PathBuf,
    root: PathBuf,
    mount: PathBuf,
    log: PathBuf,
    child: Option<std::process::Child>,
    /// Power cuts so far.
    pub cuts: u32,
}

/// Whether `mount` is a mount point of a FUSE file system now.
fn fuse_mounted(mount: &Path) -> bool {
    let Ok(mount) = mount.canonicalize() else {
        return false;
    };
    let want = mount.display().to_string();
    std::fs::read_to_string("/proc/self/mountinfo")
        .unwrap_or_default()
        .lines()
        .any(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            f.get(4) == Some(&want.as_str()) && l.contains(" - fuse")
        })
}

impl Mounted {
    /// Serves `root` at `mount` (both directories, created if missing) with
    /// the `powercut` binary at `binary`, its stderr appended to `log`.
    pub fn start(binary: &Path, root: &Path, mount: &Path, log: &Path) -> std::io::Result<Mounted> {
        std::fs::create_dir_all(root)?;
        std::fs::create_dir_all(mount)?;
        let mut m = Mounted {
            binary: binary.to_path_buf(),
            root: root.to_path_buf(),
            mount: mount.to_path_buf(),
            log: log.to_path_buf(),
            child: None,
            cuts: 0,
        };
        m.spawn()?;
        Ok(m)
    }

    fn spawn(&mut self) -> std::io::Result<()> {
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)?;
        let mut child = std::process::Command::new(&self.binary)
            .arg(&self.root)
            .arg(&self.mount)
            .stdout(std::process::Stdio::null())
            .stderr(log)
            .spawn()?;
        let started = std::time::Instant::now();
        while !fuse_mounted(&self.mount) {
            if let Some(status) = child.try_wait()? {
                return Err(std::io::Error::other(format!(
                    "powercut exited ({status}) before it mounted {}; see {}",
                    self.mount.display(),
                    self.log.display()
                )));
            }
            if started.elapsed() > Duration::from_secs(30) {
                let _ = child.kill();
                return Err(std::io::Error::other("powercut did not mount within 30 s"));
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        self.child = Some(child);
        Ok(())
    }

    /// Where the file system is seen.
    pub fn path(&self) -> &Path {
        &self.mount
    }

    /// Cuts the power: every write not yet fsynced is lost. The process is
    /// SIGKILLed and its dead mount detached; nothing is served until
    /// [`Mounted::restart`].
    pub fn cut(&mut self) -> std::io::Result<()> {
        if let Some(mut child) = self.child.take() {
            child.kill()?;
            child.wait()?;
        }
        self.cuts += 1;
        self.unmount()
    }

    fn unmount(&self) -> std::io::Result<()> {
        if !fuse_mounted(&self.mount) {
            return Ok(());
        }
        let status = std::process::Command::new("umount")
            .arg("-l")
            .arg(&self.mount)
            .status()?;
        if !status.success() && fuse_mounted(&self.mount) {
            return Err(std::io::Error::other(format!(
                "umount -l {} failed: {status}",
                self.mount.display()
            )));
        }
        Ok(())
    }

    /// Power back on: the file system again, on what the directory holds.
    pub fn restart(&mut self) -> std::io::Result<()> {
        self.spawn()
    }
}

impl Drop for Mounted {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
        let _ = self.unmount();
    }
}
