#pragma once
/// Thin POSIX file wrappers: full-length pread/pwrite that throw IoError/FormatError naming
/// the file, and crash-safe output (write to a temporary name, fsync, rename, fsync the folder).
#include <atomic>
#include <cstdint>
#include <exception>
#include <string>
#include <thread>

namespace brickray {

/// Move-only owner of a file descriptor.
class File {
  public:
    File() = default;
    /// Opens for reading; throws IoError naming the path.
    static File openRead(const std::string& path);
    /// Creates (truncating) for read+write; throws IoError.
    static File create(const std::string& path);
    /// Opens an existing file for writing, without truncating it; throws IoError.
    static File openWrite(const std::string& path);
    /// Opens an existing file for read+write, without truncating it; throws IoError.
    static File openUpdate(const std::string& path);
    /// Creates an unnamed temporary file in dir (O_TMPFILE); returns a closed File when the
    /// file system cannot, and throws IoError when dir is not writable.
    static File createAnonymous(const std::string& dir, const std::string& nameForMessages);
    /// Creates an unnamed file in memory (memfd: never written back to a disk); returns a
    /// closed File where the system cannot.
    static File createMemory(const std::string& nameForMessages);
    File(File&& o) noexcept : mFd(o.mFd), mPath(std::move(o.mPath)) { o.mFd = -1; }
    File& operator=(File&& o) noexcept;
    File(const File&) = delete;
    File& operator=(const File&) = delete;
    ~File();

    int fd() const { return mFd; }
    const std::string& path() const { return mPath; }
    bool isOpen() const { return mFd >= 0; }
    uint64_t size() const;
    /// Reads exactly n bytes at offset; throws FormatError if the file ends first ("what" names
    /// the thing being read in the message).
    void readAt(void* dst, size_t n, uint64_t offset, const char* what = "data") const;
    /// Reads up to n bytes at offset, returns the count (short only at end of file).
    size_t readSomeAt(void* dst, size_t n, uint64_t offset) const;
    /// Writes exactly n bytes at offset; throws IoError (ENOSPC, EFBIG, EIO, ...).
    void writeAt(const void* src, size_t n, uint64_t offset);
    /// Copies n bytes from src at srcOffset to this file at dstOffset (copy_file_range).
    void copyFrom(const File& src, uint64_t srcOffset, uint64_t n, uint64_t dstOffset);
    /// Asks the kernel to start reading [offset, offset + n) in the background (a hint).
    void willNeed(uint64_t offset, uint64_t n) const;
    void sync();
    void close();
    /// A second descriptor on the same file opened with O_DIRECT for large aligned writes, or a
    /// closed File where the file system does not support it.
    File reopenDirect() const;

  private:
    /// open(2) with flags (and O_CLOEXEC); throws IoError "`what` 'path': reason".
    static File openWith(const std::string& path, int flags, const char* what);
    int mFd = -1;
    std::string mPath;
};

/// A file written under a temporary name beside its final path and renamed into place by
/// commit(). If destroyed without commit (error, exception) the temporary is removed. A crash
/// leaves only the temporary name, which no reader mistakes for the final file.
class AtomicOutputFile {
  public:
    /// shared: the temporary is a named file from the start (other processes open it by
    /// tempPath()); it is removed when SIGTERM/SIGINT/SIGHUP end the process, and a crash
    /// (SIGKILL) can leave that name behind, never a file at the final path.
    explicit AtomicOutputFile(const std::string& finalPath, bool shared = false);
    ~AtomicOutputFile();
    File& file() { return mFile; }
    const std::string& tempPath() const { return mTempPath; }
    /// fsync, rename to the final path, fsync the folder.
    void commit();

  private:
    std::string mFinalPath, mTempPath;
    File mFile;
    bool mAnonymous = false, mLinked = false;
    bool mCommitted = false;
    int mSignalSlot = -1;  ///< shared: the name is removed if a signal ends the process
};

/// The names prefix + "1" ... prefix + "count" (files one process creates for others), removed
/// when this object ends, and also when SIGTERM, SIGINT or SIGHUP end the process.
class TemporaryNames {
  public:
    TemporaryNames(std::string prefix, int count);
    ~TemporaryNames() { remove(); }
    TemporaryNames(const TemporaryNames&) = delete;
    TemporaryNames& operator=(const TemporaryNames&) = delete;
    /// The i-th name, 1 <= i <= count.
    std::string path(int i) const;
    /// Removes the names now (open descriptors keep the files).
    void remove();

  private:
    std::string mPrefix;
    int mCount = 0;
    int mSlot = -1;
};

/// Sequential writer of a large region of a file, starting at a 4096-aligned offset: full
/// 4096-byte blocks go through O_DIRECT when available (no page-cache copy, several times
/// faster for multi-GB stores), the unaligned tail through the normal descriptor at finish().
/// Two buffers of bufferBytes each: a full one is written by a background thread while the
/// caller fills the other (a write error is thrown by the next flush or by finish()).
class SequentialWriter {
  public:
    SequentialWriter(File& file, uint64_t startOffset, size_t bufferBytes);
    ~SequentialWriter();
    SequentialWriter(const SequentialWriter&) = delete;
    SequentialWriter& operator=(const SequentialWriter&) = delete;
    /// Offset at which the next appended byte will land.
    uint64_t position() const { return mOffset + mUsed; }
    void append(const void* data, size_t n);
    /// n bytes of the buffer to fill in place (from any threads), then commit(n); nullptr when
    /// n does not fit (append instead).
    char* reserve(size_t n);
    void commit(size_t n);
    /// Writes what is buffered and waits for every write (call once at the end).
    void finish();

  private:
    /// Hands the buffer's whole blocks (all: everything) to the background write and goes on
    /// in the other buffer with the tail.
    void flushBlocks(bool all);
    void writeBlocks(const char* p, size_t n, uint64_t at);
    /// Waits for the background write; rethrows its error.
    void waitWrite();
    File& mFile;
    File mDirect;
    uint64_t mOffset;
    char* mBufs[2] = {nullptr, nullptr};
    char* mBuf = nullptr;
    size_t mCap, mUsed = 0;
    std::thread mWriting;
    std::exception_ptr mWriteError;
};

/// Appends records from many threads to one file in large writes, optionally direct (O_DIRECT,
/// so data far larger than memory does not churn the page cache). Each writer fills its own
/// aligned chunk, reserved at the file's end (`end`, shared with anyone else appending, kept
/// 4096-aligned here); a record's offset is known at once, its bytes are readable after
/// flush(). The unused tail of a flushed chunk stays a hole.
class ChunkedAppender {
  public:
    /// One writer's chunk; use one per thread, and flush them all before reading back.
    class Chunk {
      public:
        Chunk() = default;
        Chunk(const Chunk&) = delete;
        Chunk& operator=(const Chunk&) = delete;
        ~Chunk();

      private:
        friend class ChunkedAppender;
        char* buf = nullptr;
        uint64_t base = 0;
        size_t used = 0;
        bool reserved = false;
    };
    /// direct: write around the page cache where the file system allows it.
    ChunkedAppender(File& file, std::atomic<uint64_t>& end, size_t chunkBytes, bool direct);
    /// Copies n bytes into c (thread-safe across chunks); returns their file offset.
    uint64_t append(Chunk& c, const void* data, size_t n);
    /// Writes what c holds; c then starts a new chunk with its next append.
    void flush(Chunk& c);

  private:
    uint64_t reserve(uint64_t n);
    File& mFile;
    File mDirect;
    std::atomic<uint64_t>& mEnd;
    size_t mCap;
};

/// MemAvailable of /proc/meminfo in bytes (0 when unknown).
uint64_t availableMemoryBytes();

/// True if s ends with suffix (file-name extension checks).
bool endsWith(const std::string& s, const std::string& suffix);
/// Removes a file if it exists; never throws.
void removeQuietly(const std::string& path);
bool fileExists(const std::string& path);
std::string parentDirectory(const std::string& path);
}  // namespace brickray
