#include "file_io.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <mutex>
#include <utility>
#include <vector>

#include "core/error.h"

namespace brickray {

namespace {

/// Named temporaries removed when the process is told to end (SIGTERM, SIGINT, SIGHUP: what
/// mpirun sends every rank when one of them fails): a fixed table, so that the handler neither
/// allocates nor locks.
constexpr int kTempSlots = 8;
struct TempSlot {
    std::atomic<bool> claimed{false}, ready{false};
    char path[4096];
    int count = 0;  ///< 0: path is the name; n > 0: the names are path + "1" ... path + "n"
};
TempSlot gTemps[kTempSlots];

/// Async-signal-safe: unlinks prefix followed by the decimal i.
void unlinkNumbered(const char* prefix, int i) {
    char name[sizeof(TempSlot::path) + 12];
    size_t n = 0;
    while (prefix[n] != 0) {
        name[n] = prefix[n];
        ++n;
    }
    char digits[12];
    int d = 0;
    do {
        digits[d++] = char('0' + i % 10);
        i /= 10;
    } while (i > 0);
    while (d > 0) name[n++] = digits[--d];
    name[n] = 0;
    ::unlink(name);
}

void removeTempsAndReraise(int sig) {
    for (TempSlot& t : gTemps) {
        if (!t.ready.load()) continue;
        if (t.count == 0) ::unlink(t.path);
        for (int i = 1; i <= t.count; ++i) unlinkNumbered(t.path, i);
    }
    ::signal(sig, SIG_DFL);
    ::raise(sig);
}

/// The slot now holding path (or the count names numbered after it), or -1 (table full, path
/// too long: then only a crash's usual leftover, the temporary names).
int removeOnTermination(const std::string& path, int count = 0) {
    static std::once_flag once;
    std::call_once(once, [] {
        for (int sig : {SIGTERM, SIGINT, SIGHUP}) {
            struct sigaction old {};
            if (::sigaction(sig, nullptr, &old) != 0 || old.sa_handler != SIG_DFL) continue;
            struct sigaction sa {};
            sa.sa_handler = removeTempsAndReraise;
            sigemptyset(&sa.sa_mask);
            ::sigaction(sig, &sa, nullptr);
        }
    });
    if (path.size() >= sizeof(TempSlot::path)) return -1;
    for (int i = 0; i < kTempSlots; ++i) {
        if (gTemps[i].claimed.exchange(true)) continue;
        std::memcpy(gTemps[i].path, path.c_str(), path.size() + 1);
        gTemps[i].count = count;
        gTemps[i].ready.store(true);
        return i;
    }
    return -1;
}

void keepOnTermination(int slot) {
    if (slot < 0) return;
    gTemps[slot].ready.store(false);
    gTemps[slot].claimed.store(false);
}

}  // namespace

File File::openWith(const std::string& path, int flags, const char* what) {
    File f;
    f.mPath = path;
    f.mFd = ::open(path.c_str(), flags | O_CLOEXEC, 0644);
    if (f.mFd < 0) throwErrno(what, path, errno);
    return f;
}

File File::openRead(const std::string& path) {
    File f = openWith(path, O_RDONLY, "open");
    struct stat st {};
    if (::fstat(f.mFd, &st) == 0 && S_ISDIR(st.st_mode))
        throw IoError(fmt::format("open '{}': is a directory", path));
    return f;
}

File File::create(const std::string& path) {
    return openWith(path, O_RDWR | O_CREAT | O_TRUNC, "create");
}

File File::openUpdate(const std::string& path) { return openWith(path, O_RDWR, "open for update"); }

File File::openWrite(const std::string& path) {
    return openWith(path, O_WRONLY, "open for writing");
}

File File::createMemory(const std::string& nameForMessages) {
    File f;
    f.mPath = nameForMessages;
    f.mFd = ::memfd_create("brickray-scratch", MFD_CLOEXEC);
    return f;
}

File File::createAnonymous(const std::string& dir, const std::string& nameForMessages) {
    File f;
    f.mPath = nameForMessages;
    f.mFd = ::open(dir.c_str(), O_TMPFILE | O_RDWR | O_CLOEXEC, 0644);
    if (f.mFd < 0) {
        int err = errno;
        if (err == EOPNOTSUPP || err == EISDIR || err == EINVAL) return File();  // no O_TMPFILE
        throwErrno("create temporary file in", dir, err);
    }
    return f;
}

File& File::operator=(File&& o) noexcept {
    if (this != &o) {
        if (mFd >= 0) ::close(mFd);
        mFd = o.mFd;
        mPath = std::move(o.mPath);
        o.mFd = -1;
    }
    return *this;
}

File::~File() {
    if (mFd >= 0) ::close(mFd);
}

uint64_t File::size() const {
    struct stat st {};
    if (::fstat(mFd, &st) != 0) throwErrno("stat", mPath, errno);
    return uint64_t(st.st_size);
}

size_t File::readSomeAt(void* dst, size_t n, uint64_t offset) const {
    size_t done = 0;
    auto* p = static_cast<char*>(dst);
    while (done < n) {
        ssize_t r = ::pread(mFd, p + done, n - done, off_t(offset + done));
        if (r < 0) {
            if (errno == EINTR) continue;
            throwErrno("read", mPath, errno);
        }
        if (r == 0) break;
        done += size_t(r);
    }
    return done;
}

void File::readAt(void* dst, size_t n, uint64_t offset, const char* what) const {
    size_t got = readSomeAt(dst, n, offset);
    if (got != n)
        throw FormatError(fmt::format("read {} from '{}' at offset {}: got {} bytes, expected {}",
                                      what, mPath, offset, got, n));
}

void File::writeAt(const void* src, size_t n, uint64_t offset) {
    size_t done = 0;
    auto* p = static_cast<const char*>(src);
    while (done < n) {
        ssize_t r = ::pwrite(mFd, p + done, n - done, off_t(offset + done));
        if (r < 0) {
            if (errno == EINTR) continue;
            throwErrno("write", mPath, errno);
        }
        if (r == 0) throwErrno("write", mPath, ENOSPC);
        done += size_t(r);
    }
}

void File::copyFrom(const File& src, uint64_t srcOffset, uint64_t n, uint64_t dstOffset) {
    while (n > 0) {
        loff_t in = loff_t(srcOffset), out = loff_t(dstOffset);
        ssize_t r = ::copy_file_range(src.mFd, &in, mFd, &out, n, 0);
        if (r < 0 && (errno == EXDEV || errno == ENOSYS || errno == EINVAL || errno == EOPNOTSUPP))
            r = -2;  // fall back to read/write
        if (r == -2) {
            std::vector<char> buf(std::min<uint64_t>(n, 1 << 20));
            while (n > 0) {
                size_t c = std::min<uint64_t>(n, buf.size());
                src.readAt(buf.data(), c, srcOffset, "copy source");
                writeAt(buf.data(), c, dstOffset);
                n -= c;
                srcOffset += c;
                dstOffset += c;
            }
            return;
        }
        if (r < 0) {
            if (errno == EINTR) continue;
            throwErrno("write", mPath, errno);
        }
        if (r == 0) throw FormatError(fmt::format("copy from '{}': source ended early", src.mPath));
        n -= uint64_t(r);
        srcOffset += uint64_t(r);
        dstOffset += uint64_t(r);
    }
}

void File::sync() {
    if (::fsync(mFd) != 0) throwErrno("fsync", mPath, errno);
}

void File::willNeed(uint64_t offset, uint64_t n) const {
    ::posix_fadvise(mFd, off_t(offset), off_t(n), POSIX_FADV_WILLNEED);
}

File File::reopenDirect() const {
    File f;
    f.mPath = mPath;
    std::string proc = "/proc/self/fd/" + std::to_string(mFd);
    f.mFd = ::open(proc.c_str(), O_WRONLY | O_DIRECT | O_CLOEXEC);
    return f;
}

namespace {
constexpr uint64_t kAlign = 4096;  ///< O_DIRECT's offset, length and buffer alignment
uint64_t alignUp(uint64_t v) { return (v + kAlign - 1) / kAlign * kAlign; }

/// Writes the aligned n bytes at p to offset through the O_DIRECT descriptor; returns how many
/// went, fewer than n only when the file system refuses direct writes after all (the caller
/// writes the rest buffered).
size_t writeDirect(const File& direct, const char* p, size_t n, uint64_t offset,
                   const std::string& path) {
    size_t done = 0;
    while (done < n) {
        ssize_t r = ::pwrite(direct.fd(), p + done, n - done, off_t(offset + done));
        if (r < 0 && errno == EINTR) continue;
        if (r < 0 && (errno == EINVAL || errno == EOPNOTSUPP)) break;
        if (r < 0) throwErrno("write", path, errno);
        if (r == 0) throwErrno("write", path, ENOSPC);
        done += size_t(r);
    }
    return done;
}
}  // namespace

SequentialWriter::SequentialWriter(File& file, uint64_t startOffset, size_t bufferBytes)
    : mFile(file), mOffset(startOffset) {
    mCap = std::max<size_t>(bufferBytes / kAlign * kAlign, 1 << 20);
    for (char*& b : mBufs) {
        b = static_cast<char*>(std::aligned_alloc(kAlign, mCap));
        if (!b) {
            std::free(mBufs[0]);
            throw std::bad_alloc();
        }
    }
    mBuf = mBufs[0];
    if (startOffset % kAlign == 0) mDirect = file.reopenDirect();
}

SequentialWriter::~SequentialWriter() {
    if (mWriting.joinable()) mWriting.join();  // (an error here is the caller's already)
    for (char* b : mBufs) std::free(b);
}

void SequentialWriter::append(const void* data, size_t n) {
    const char* p = static_cast<const char*>(data);
    while (n > 0) {
        size_t c = std::min(n, mCap - mUsed);
        std::memcpy(mBuf + mUsed, p, c);
        mUsed += c;
        p += c;
        n -= c;
        if (mUsed == mCap) flushBlocks(false);
    }
}

char* SequentialWriter::reserve(size_t n) {
    if (mCap - mUsed < n) flushBlocks(false);
    return mCap - mUsed < n ? nullptr : mBuf + mUsed;
}

void SequentialWriter::commit(size_t n) {
    BRICKRAY_CHECK_LE(mUsed + n, mCap);
    mUsed += n;
    if (mUsed == mCap) flushBlocks(false);
}

void SequentialWriter::writeBlocks(const char* p, size_t n, uint64_t at) {
    if (mDirect.isOpen() && n % kAlign == 0) {
        const size_t done = writeDirect(mDirect, p, n, at, mFile.path());
        if (done == n) return;
        mDirect = File();  // not after all
        p += done, at += done, n -= done;
    }
    mFile.writeAt(p, n, at);
}

void SequentialWriter::waitWrite() {
    if (mWriting.joinable()) mWriting.join();
    if (mWriteError) std::rethrow_exception(std::exchange(mWriteError, nullptr));
}

void SequentialWriter::flushBlocks(bool all) {
    const size_t blocks = all ? mUsed : mUsed / kAlign * kAlign;
    if (blocks == 0) return;
    waitWrite();  // the other buffer is free again
    char* full = mBuf;
    char* next = full == mBufs[0] ? mBufs[1] : mBufs[0];
    std::memcpy(next, full + blocks, mUsed - blocks);
    const uint64_t at = mOffset;
    mOffset += blocks;
    mUsed -= blocks;
    mBuf = next;
    mWriting = std::thread([this, full, blocks, at] {
        try {
            writeBlocks(full, blocks, at);
        } catch (...) {
            mWriteError = std::current_exception();
        }
    });
}

void SequentialWriter::finish() {
    flushBlocks(false);
    flushBlocks(true);
    waitWrite();
    mDirect = File();
}

ChunkedAppender::Chunk::~Chunk() { std::free(buf); }

ChunkedAppender::ChunkedAppender(File& file, std::atomic<uint64_t>& end, size_t chunkBytes,
                                 bool direct)
    : mFile(file),
      mDirect(direct ? file.reopenDirect() : File()),
      mEnd(end),
      mCap(alignUp(chunkBytes)) {}

uint64_t ChunkedAppender::reserve(uint64_t n) {
    uint64_t old = mEnd.load();
    while (!mEnd.compare_exchange_weak(old, alignUp(old) + n)) {
    }
    return alignUp(old);
}

uint64_t ChunkedAppender::append(Chunk& c, const void* data, size_t n) {
    if (n > mCap) {  // larger than a chunk: on its own
        const uint64_t at = reserve(n);
        mFile.writeAt(data, n, at);
        return at;
    }
    if (c.reserved && c.used + n > mCap) flush(c);
    if (!c.buf) {
        c.buf = static_cast<char*>(std::aligned_alloc(kAlign, mCap));
        if (!c.buf) throw std::bad_alloc();
    }
    if (!c.reserved) {
        c.base = reserve(mCap);
        c.used = 0;
        c.reserved = true;
    }
    std::memcpy(c.buf + c.used, data, n);
    const uint64_t at = c.base + c.used;
    c.used += n;
    return at;
}

void ChunkedAppender::flush(Chunk& c) {
    if (!c.reserved) return;
    c.reserved = false;
    if (c.used == 0) return;
    const size_t blocks = size_t(alignUp(c.used));
    std::memset(c.buf + c.used, 0, blocks - c.used);
    // Chunks flush from several threads, so a refusal of direct writes is not remembered.
    const size_t done =
        mDirect.isOpen() ? writeDirect(mDirect, c.buf, blocks, c.base, mFile.path()) : 0;
    if (done < c.used) mFile.writeAt(c.buf + done, c.used - done, c.base + done);
}

uint64_t availableMemoryBytes() {
    std::FILE* f = std::fopen("/proc/meminfo", "r");
    if (!f) return 0;
    char line[256];
    unsigned long long kib = 0;
    while (std::fgets(line, sizeof line, f))
        if (std::sscanf(line, "MemAvailable: %llu kB", &kib) == 1) break;
    std::fclose(f);
    return uint64_t(kib) * 1024;
}

void File::close() {
    if (mFd >= 0) {
        int r = ::close(mFd);
        mFd = -1;
        if (r != 0) throwErrno("close", mPath, errno);
    }
}

AtomicOutputFile::AtomicOutputFile(const std::string& finalPath, bool shared)
    : mFinalPath(finalPath), mTempPath(finalPath + ".partial-" + std::to_string(::getpid())) {
    // Prefer an unnamed O_TMPFILE: a crash before commit leaves nothing behind at all.
    if (!shared) mFile = File::createAnonymous(parentDirectory(finalPath), finalPath);
    mAnonymous = mFile.isOpen();
    if (!mAnonymous) {
        mFile = File::create(mTempPath);
        if (shared) mSignalSlot = removeOnTermination(mTempPath);
    }
}

AtomicOutputFile::~AtomicOutputFile() {
    if (!mCommitted) {
        mFile = File();
        if (!mAnonymous || mLinked) removeQuietly(mTempPath);
    }
    keepOnTermination(mSignalSlot);
}

void AtomicOutputFile::commit() {
    mFile.sync();
    if (mAnonymous) {
        std::string procPath = "/proc/self/fd/" + std::to_string(mFile.fd());
        removeQuietly(mTempPath);
        if (::linkat(AT_FDCWD, procPath.c_str(), AT_FDCWD, mTempPath.c_str(), AT_SYMLINK_FOLLOW) !=
            0)
            throwErrno("link temporary output to", mTempPath, errno);
        mLinked = true;
    }
    mFile.close();
    if (::rename(mTempPath.c_str(), mFinalPath.c_str()) != 0)
        throwErrno("rename '" + mTempPath + "' to", mFinalPath, errno);
    mCommitted = true;
    keepOnTermination(mSignalSlot);
    mSignalSlot = -1;
    std::string dir = parentDirectory(mFinalPath);
    int dfd = ::open(dir.c_str(), O_RDONLY | O_DIRECTORY | O_CLOEXEC);
    if (dfd >= 0) {
        ::fsync(dfd);
        ::close(dfd);
    }
}

TemporaryNames::TemporaryNames(std::string prefix, int count)
    : mPrefix(std::move(prefix)), mCount(count), mSlot(removeOnTermination(mPrefix, count)) {}

std::string TemporaryNames::path(int i) const { return mPrefix + std::to_string(i); }

void TemporaryNames::remove() {
    if (mCount == 0) return;
    for (int i = 1; i <= mCount; ++i) removeQuietly(path(i));
    keepOnTermination(mSlot);
    mSlot = -1;
    mCount = 0;
}

bool endsWith(const std::string& s, const std::string& suffix) {
    return s.size() >= suffix.size() &&
           s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

void removeQuietly(const std::string& path) { ::unlink(path.c_str()); }

bool fileExists(const std::string& path) {
    struct stat st {};
    return ::stat(path.c_str(), &st) == 0;
}

std::string parentDirectory(const std::string& path) {
    auto p = std::filesystem::path(path).parent_path();
    return p.empty() ? std::string(".") : p.string();
}

}  // namespace brickray
