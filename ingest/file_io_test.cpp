// The named temporaries of file_io: removed when their owner ends, and when a signal ends the
// process (what mpirun sends the surviving ranks when one fails).
#include "ingest/file_io.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>
#include <vector>

#include "core/error.h"
#include "ingest/test_support.h"

namespace brickray {
namespace {

namespace fs = std::filesystem;

TEST(TemporaryNames, NumbersFromOneAndRemovesOnDestruction) {
    const std::string prefix = testing_support::tempPath("names") + ".part-";
    {
        TemporaryNames names(prefix, 3);
        EXPECT_EQ(names.path(1), prefix + "1");
        EXPECT_EQ(names.path(3), prefix + "3");
        for (int i = 1; i <= 3; ++i) File::create(names.path(i));
        for (int i = 1; i <= 3; ++i) EXPECT_TRUE(fs::exists(prefix + std::to_string(i)));
    }
    for (int i = 1; i <= 3; ++i) EXPECT_FALSE(fs::exists(prefix + std::to_string(i))) << i;
}

TEST(TemporaryNames, RemoveKeepsOpenDescriptorsAndMissingNamesAreFine) {
    const std::string prefix = testing_support::tempPath("names2") + ".p";
    TemporaryNames names(prefix, 2);
    File kept = File::create(names.path(1));  // name 2 is never created
    kept.writeAt("abc", 3, 0);
    names.remove();
    EXPECT_FALSE(fs::exists(prefix + "1"));
    char back[3] = {};
    kept.readAt(back, 3, 0);
    EXPECT_EQ(std::string(back, 3), "abc");
}

// A process ended by SIGTERM takes the names with it: the signal handler unlinks them (numbers
// of several digits included) and the process still dies of the signal.
TEST(TemporaryNames, SigtermRemovesTheNames) {
    const std::string prefix = testing_support::tempPath("names3") + ".part-";
    const int count = 12;
    const pid_t child = ::fork();
    ASSERT_GE(child, 0);
    if (child == 0) {
        TemporaryNames names(prefix, count);
        for (int i = 1; i <= count; ++i) File::create(names.path(i));
        ::raise(SIGTERM);
        ::_exit(0);  // not reached: the handler re-raises with the default action
    }
    int status = 0;
    ASSERT_EQ(::waitpid(child, &status, 0), child);
    ASSERT_TRUE(WIFSIGNALED(status)) << "status " << status;
    EXPECT_EQ(WTERMSIG(status), SIGTERM);
    for (int i = 1; i <= count; ++i) EXPECT_FALSE(fs::exists(prefix + std::to_string(i))) << i;
}

// The writer's two buffers (one written in the background while the other fills) keep every
// byte in order across many flushes, from append and reserve/commit, at aligned and unaligned
// starts; a failed background write is reported, not lost.
TEST(SequentialWriter, BytesLandInOrderAcrossManyFlushes) {
    for (uint64_t start : {uint64_t(0), uint64_t(4096), uint64_t(1000)}) {
        SCOPED_TRACE(start);
        const std::string path = testing_support::tempPath("seq.bin");
        File f = File::create(path);
        std::vector<char> want(start, 0);
        {
            SequentialWriter w(f, start, 1 << 20);  // 1 MiB buffers: ~9 flushes below
            uint32_t x = 12345;
            for (int piece = 0; piece < 300; ++piece) {
                const size_t n = 1 + (x = x * 1103515245u + 12345u) % 60000;
                std::vector<char> bytes(n);
                for (size_t i = 0; i < n; ++i) bytes[i] = char((x >> 8) + i * 7);
                char* dst = piece % 2 ? w.reserve(n) : nullptr;
                if (dst) {
                    std::copy(bytes.begin(), bytes.end(), dst);
                    w.commit(n);
                } else {
                    w.append(bytes.data(), n);
                }
                want.insert(want.end(), bytes.begin(), bytes.end());
                EXPECT_EQ(w.position(), want.size());
            }
            w.finish();
        }
        ASSERT_EQ(f.size(), want.size());
        std::vector<char> got(want.size());
        f.readAt(got.data(), got.size(), 0);
        EXPECT_TRUE(got == want);
    }
}

TEST(SequentialWriter, AFailedBackgroundWriteIsThrown) {
    File full = File::openWrite("/dev/full");  // every write fails with ENOSPC
    SequentialWriter w(full, 0, 1 << 20);
    std::vector<char> bytes(3 << 20, 'x');
    bool thrown = false;
    try {
        w.append(bytes.data(), bytes.size());
        w.finish();
    } catch (const Error&) {
        thrown = true;
    }
    EXPECT_TRUE(thrown);
}

}  // namespace
}  // namespace brickray
