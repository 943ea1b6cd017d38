// Label lists: MRIcron .txt tables, selection by name (any case) or id, bad lines named.
#include "render/labels.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "core/error.h"
#include "ingest/test_support.h"

namespace brickray {
namespace {

using testing_support::tempPath;

const char* kTemplates = "/usr/share/mricron/templates/";

TEST(LabelTable, ReadsListsAndSelectsByNameOrId) {
    const std::string txt = tempPath("labels.txt");
    {
        std::ofstream f(txt);
        f << "0\tUnclassified\n1 Precentral_L 2001\n2 Precentral_R 2002\n200 Far_Away\n";
    }
    LabelTable t = LabelTable::load(txt);
    EXPECT_EQ(t.labels.size(), 4u);
    EXPECT_EQ(t.name(200), "Far_Away");
    auto ids = t.resolve({"precentral_r", "1", "Far_Away"});
    EXPECT_EQ(ids, (std::set<uint32_t>{1, 2, 200}));
    EXPECT_THROW(t.resolve({"Hippocampus"}), UsageError);
    {
        std::ofstream f(txt);
        f << "x Bad\n";
    }
    try {
        LabelTable::load(txt);
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("line 1"), std::string::npos) << e.what();
    }
    if (std::filesystem::exists(std::string(kTemplates) + "aal.nii.gz")) {
        const std::string beside = LabelTable::findBeside(std::string(kTemplates) + "aal.nii.gz");
        ASSERT_FALSE(beside.empty());
        LabelTable aal = LabelTable::load(beside);
        EXPECT_EQ(aal.resolve({"Hippocampus_L"}), (std::set<uint32_t>{37}));
    }
}

}  // namespace
}  // namespace brickray
