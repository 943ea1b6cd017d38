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

TEST(LabelTable, ReadsFreeSurferAndItkSnapTablesWithTheirColoursAndOpacities) {
    const std::string fsLut = tempPath("FreeSurferColorLUT.txt");
    {
        std::ofstream f(fsLut);
        f << "#No. Label Name:                R   G   B   A\n\n"
             "0   Unknown                     0   0   0   0\n"
             "2   Left-Cerebral-White-Matter  245 245 245 0\n"
             "17  Left-Hippocampus            220 216  20 0\n"
             "99  Half-Seen                   10  20  30  128\n";
    }
    LabelTable fsT = LabelTable::load(fsLut);
    EXPECT_EQ(fsT.labels.size(), 4u);
    EXPECT_EQ(fsT.name(17), "Left-Hippocampus");
    EXPECT_EQ(fsT.color(17), (std::array<double, 3>{220 / 255.0, 216 / 255.0, 20 / 255.0}));
    EXPECT_EQ(fsT.opacity(17), 1.0);
    EXPECT_NEAR(fsT.opacity(99), 1 - 128 / 255.0, 1e-12);
    EXPECT_EQ(fsT.resolve({"left-hippocampus"}), (std::set<uint32_t>{17}));

    const std::string snap = tempPath("seg.label");
    {
        std::ofstream f(snap);
        f << "# ITK-SnAP Label Description File\n"
             "    0     0    0    0        0  0  0    \"Clear Label\"\n"
             "    1   255    0    0        1  1  1    \"Label 1\"\n"
             "    2     0  128  255      0.5  1  1    \"Grey matter\"\n"
             "    3     0  255    0        1  0  1    \"Hidden\"\n";
    }
    LabelTable s = LabelTable::load(snap);
    EXPECT_EQ(s.labels.size(), 4u);
    EXPECT_EQ(s.name(2), "Grey matter");
    EXPECT_EQ(s.color(2), (std::array<double, 3>{0, 128 / 255.0, 1}));
    EXPECT_EQ(s.opacity(2), 0.5);
    EXPECT_EQ(s.opacity(3), 0.0);  // VIS 0
    EXPECT_EQ(s.resolve({"Grey matter"}), (std::set<uint32_t>{2}));
    {
        std::ofstream f(snap);
        f << "    1   255    0    0        1.5  1  1    \"Too opaque\"\n";
    }
    try {
        LabelTable::load(snap);
        FAIL();
    } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("line 1: opacity '1.5'"), std::string::npos)
            << e.what();
    }
    {
        std::ofstream f(fsLut);
        f << "5 Name 10 20 30 999\n";
    }
    EXPECT_THROW(LabelTable::load(fsLut), Error);
}

}  // namespace
}  // namespace brickray
