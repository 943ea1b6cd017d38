// The named temporaries of file_io: removed when their owner ends, and when a signal ends the
// process (what mpirun sends the surviving ranks when one fails).
#include "ingest/file_io.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <csignal>
#include <filesystem>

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

}  // namespace
}  // namespace brickray
