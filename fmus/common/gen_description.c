/* Build-time tool: writes modelDescription.xml (FMI 2.0 or 3.0) and, for FMI 3.0, buildDescription.xml from the
 * model's variables table, so both descriptions come from the one table the FMU itself is compiled from.
 * usage: gen_description <2|3> <fmu staging dir> <source file>... (writes modelDescription.xml and sources/buildDescription.xml) */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model_api.h"

typedef struct {
    const char *name;
    int kg, m, s, rad;
} UnitDefinition;

/* SI base-unit exponents of every unit a model may use; an unknown unit stops the build. */
static const UnitDefinition UNITS[] = {
    {"m", 0, 1, 0, 0},        {"kg", 1, 0, 0, 0},          {"s", 0, 0, 1, 0},       {"rad", 0, 0, 0, 1},
    {"N", 1, 1, -2, 0},       {"N.m", 1, 2, -2, 0},        {"N.m2", 1, 3, -2, 0},   {"N/m", 1, 0, -2, 0},
    {"N.s/m", 1, 0, -1, 0},   {"N.m.s/rad", 1, 2, -1, -1}, {"N.m/rad", 1, 2, -2, -1}, {"m/s", 0, 1, -1, 0},
    {"m/s2", 0, 1, -2, 0},    {"rad/s", 0, 0, -1, 1},      {"rad/s2", 0, 0, -2, 1},      {"s/m", 0, -1, 1, 0},    {"N.s", 1, 1, -1, 0},
    {"Pa", 1, -1, -2, 0},     {"kg.m2", 1, 2, 0, 0},       {"1/s", 0, 0, -1, 0},
};
#define N_UNITS (sizeof UNITS / sizeof UNITS[0])

static const UnitDefinition *find_unit(const char *name) {
    for (size_t i = 0; i < N_UNITS; i++) {
        if (strcmp(UNITS[i].name, name) == 0) return &UNITS[i];
    }
    return NULL;
}

static int has_unit(const VariableInfo *info) { return strcmp(info->unit, "1") != 0; }

static void write_escaped(FILE *out, const char *text) {
    for (; *text; text++) {
        switch (*text) {
        case '&': fputs("&amp;", out); break;
        case '<': fputs("&lt;", out); break;
        case '>': fputs("&gt;", out); break;
        case '"': fputs("&quot;", out); break;
        default: fputc(*text, out);
        }
    }
}

static const char *causality_name(Causality causality) {
    static const char *names[] = {"parameter", "input", "output", "independent"};
    return names[causality];
}

static const char *variability_name(Variability variability) {
    static const char *names[] = {"fixed", "tunable", "continuous"};
    return names[variability];
}

static int unit_used(size_t unit_index) {
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (strcmp(model_variables[vr].unit, UNITS[unit_index].name) == 0) return 1;
    }
    return 0;
}

static void write_exponent(FILE *out, const char *base, int exponent) {
    if (exponent) fprintf(out, " %s=\"%d\"", base, exponent);
}

static void write_units(FILE *out) {
    fputs("  <UnitDefinitions>\n", out);
    for (size_t i = 0; i < N_UNITS; i++) {
        if (!unit_used(i)) continue;
        fprintf(out, "    <Unit name=\"%s\">\n      <BaseUnit", UNITS[i].name);
        write_exponent(out, "kg", UNITS[i].kg);
        write_exponent(out, "m", UNITS[i].m);
        write_exponent(out, "s", UNITS[i].s);
        write_exponent(out, "rad", UNITS[i].rad);
        fputs("/>\n    </Unit>\n", out);
    }
    fputs("  </UnitDefinitions>\n", out);
}

static void write_common_attributes(FILE *out, size_t vr) {
    const VariableInfo *info = &model_variables[vr];
    fprintf(out, "name=\"%s\" valueReference=\"%zu\" causality=\"%s\" variability=\"%s\" description=\"", info->name, vr,
            causality_name(info->causality), variability_name(info->variability));
    write_escaped(out, info->description);
    fputs("\"", out);
}

/* ` attribute="value"`, in the shortest decimal that reads back as the same double. */
static void write_number(FILE *out, const char *attribute, double value) {
    char text[32];
    for (int digits = 6; digits <= 17; digits++) {
        snprintf(text, sizeof text, "%.*g", digits, value);
        if (strtod(text, NULL) == value) break;
    }
    fprintf(out, " %s=\"%s\"", attribute, text);
}

static void write_start(FILE *out, double value) { write_number(out, "start", value); }

/* min and max where the model declares them; an infinite bound is no bound, so it is left out. */
static void write_range(FILE *out, size_t vr) {
    const VariableRange *range = &model_ranges[vr];
    if (!range->declared) return;
    if (isfinite(range->min)) write_number(out, "min", range->min);
    if (isfinite(range->max)) write_number(out, "max", range->max);
}

static int has_start(const VariableInfo *info) {
    return info->causality == CAUSALITY_PARAMETER || info->causality == CAUSALITY_INPUT;
}

static void write_variables_fmi3(FILE *out) {
    fputs("  <ModelVariables>\n", out);
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *info = &model_variables[vr];
        fputs("    <Float64 ", out);
        write_common_attributes(out, vr);
        if (has_unit(info)) fprintf(out, " unit=\"%s\"", info->unit);
        if (has_start(info)) write_start(out, info->start);
        write_range(out, vr);
        fputs("/>\n", out);
    }
    fputs("  </ModelVariables>\n", out);
}

static void write_variables_fmi2(FILE *out) {
    fputs("  <ModelVariables>\n", out);
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        const VariableInfo *info = &model_variables[vr];
        fprintf(out, "    <!-- index %zu -->\n    <ScalarVariable ", vr + 1);
        write_common_attributes(out, vr);
        fputs(">\n      <Real", out);
        if (has_unit(info)) fprintf(out, " unit=\"%s\"", info->unit);
        if (has_start(info)) write_start(out, info->start);
        write_range(out, vr);
        fputs("/>\n    </ScalarVariable>\n", out);
    }
    fputs("  </ModelVariables>\n", out);
}

static void write_structure_fmi3(FILE *out) {
    fputs("  <ModelStructure>\n", out);
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].causality == CAUSALITY_OUTPUT) fprintf(out, "    <Output valueReference=\"%zu\"/>\n", vr);
    }
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].causality == CAUSALITY_OUTPUT)
            fprintf(out, "    <InitialUnknown valueReference=\"%zu\"/>\n", vr);
    }
    fputs("  </ModelStructure>\n", out);
}

static void write_structure_fmi2(FILE *out) {
    fputs("  <ModelStructure>\n    <Outputs>\n", out);
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].causality == CAUSALITY_OUTPUT) fprintf(out, "      <Unknown index=\"%zu\"/>\n", vr + 1);
    }
    fputs("    </Outputs>\n    <InitialUnknowns>\n", out);
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (model_variables[vr].causality == CAUSALITY_OUTPUT) fprintf(out, "      <Unknown index=\"%zu\"/>\n", vr + 1);
    }
    fputs("    </InitialUnknowns>\n  </ModelStructure>\n", out);
}

static void write_header(FILE *out, int fmi_version) {
    fprintf(out, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiModelDescription fmiVersion=\"%s\" modelName=\"%s\" %s=\"%s\"\n",
            fmi_version == 3 ? "3.0" : "2.0", MODEL_NAME, fmi_version == 3 ? "instantiationToken" : "guid", MODEL_TOKEN);
    fputs("  description=\"", out);
    write_escaped(out, MODEL_DESCRIPTION);
    fputs("\" generationTool=\"contact-hil-rig gen_description\" variableNamingConvention=\"flat\"", out);
    if (fmi_version == 2) fputs(" numberOfEventIndicators=\"0\"", out);
    fputs(">\n", out);
}

static void write_cosimulation(FILE *out, int fmi_version, int n_sources, char **sources) {
    const char *model_identifier = MODEL_NAME;
    if (fmi_version == 3) {
        fprintf(out, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\" "
                     "canGetAndSetFMUState=\"true\" canSerializeFMUState=\"true\" hasEventMode=\"false\" "
                     "providesIntermediateUpdate=\"false\"/>\n", model_identifier);
        return;
    }
    fprintf(out, "  <CoSimulation modelIdentifier=\"%s\" canHandleVariableCommunicationStepSize=\"true\" "
                 "canGetAndSetFMUstate=\"true\" canSerializeFMUstate=\"true\">\n    <SourceFiles>\n", model_identifier);
    for (int i = 0; i < n_sources; i++) fprintf(out, "      <File name=\"%s\"/>\n", sources[i]);
    fputs("    </SourceFiles>\n  </CoSimulation>\n", out);
}

static int check_units(void) {
    for (size_t vr = 0; vr < N_VARIABLES; vr++) {
        if (has_unit(&model_variables[vr]) && !find_unit(model_variables[vr].unit)) {
            fprintf(stderr, "gen_description: variable %s has unit '%s', which the unit table does not define\n",
                    model_variables[vr].name, model_variables[vr].unit);
            return 1;
        }
    }
    return 0;
}

static FILE *open_output(const char *dir, const char *name) {
    char path[4096];
    snprintf(path, sizeof path, "%s/%s", dir, name);
    FILE *out = fopen(path, "w");
    if (!out) fprintf(stderr, "gen_description: cannot write %s\n", path);
    return out;
}

static int write_model_description(const char *dir, int fmi_version, int n_sources, char **sources) {
    FILE *out = open_output(dir, "modelDescription.xml");
    if (!out) return 1;
    write_header(out, fmi_version);
    write_cosimulation(out, fmi_version, n_sources, sources);
    write_units(out);
    fputs("  <DefaultExperiment startTime=\"0\" stopTime=\"10\" stepSize=\"0.001\"/>\n", out);
    if (fmi_version == 3) {
        write_variables_fmi3(out);
        write_structure_fmi3(out);
    } else {
        write_variables_fmi2(out);
        write_structure_fmi2(out);
    }
    fputs("</fmiModelDescription>\n", out);
    return fclose(out) != 0;
}

static int write_build_description(const char *dir, int n_sources, char **sources) {
    FILE *out = open_output(dir, "sources/buildDescription.xml");
    if (!out) return 1;
    fprintf(out, "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<fmiBuildDescription fmiVersion=\"3.0\">\n"
                 "  <BuildConfiguration modelIdentifier=\"%s\">\n    <SourceFileSet language=\"C11\">\n", MODEL_NAME);
    for (int i = 0; i < n_sources; i++) fprintf(out, "      <SourceFile name=\"%s\"/>\n", sources[i]);
    fputs("    </SourceFileSet>\n  </BuildConfiguration>\n</fmiBuildDescription>\n", out);
    return fclose(out) != 0;
}

int main(int argc, char **argv) {
    if (argc < 4 || (strcmp(argv[1], "2") != 0 && strcmp(argv[1], "3") != 0)) {
        fprintf(stderr, "usage: gen_description <2|3> <output dir> <source file>...\n");
        return 2;
    }
    if (check_units()) return 1;
    int fmi_version = atoi(argv[1]);
    int n_sources = argc - 3;
    char **sources = argv + 3;
    if (write_model_description(argv[2], fmi_version, n_sources, sources)) return 1;
    if (fmi_version == 3 && write_build_description(argv[2], n_sources, sources)) return 1;
    return 0;
}
