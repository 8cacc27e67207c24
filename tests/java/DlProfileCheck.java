import java.io.File;
import java.util.ArrayList;
import java.util.List;
import java.util.stream.Collectors;

import org.semanticweb.owlapi.apibinding.OWLManager;
import org.semanticweb.owlapi.io.FileDocumentSource;
import org.semanticweb.owlapi.io.OWLOntologyLoaderMetaData;
import org.semanticweb.owlapi.io.RDFTriple;
import org.semanticweb.owlapi.model.IRI;
import org.semanticweb.owlapi.model.MissingImportHandlingStrategy;
import org.semanticweb.owlapi.model.OWLDocumentFormat;
import org.semanticweb.owlapi.model.OWLOntology;
import org.semanticweb.owlapi.model.OWLOntologyLoaderConfiguration;
import org.semanticweb.owlapi.model.OWLOntologyManager;
import org.semanticweb.owlapi.profiles.OWL2DLProfile;
import org.semanticweb.owlapi.profiles.OWLProfileReport;
import org.semanticweb.owlapi.profiles.OWLProfileViolation;
import org.semanticweb.owlapi.util.SimpleIRIMapper;

/**
 * Loads ontology documents with the OWL API and checks them against the OWL 2 DL profile.
 *
 * <p>Usage: {@code java DlProfileCheck [--map IRI=FILE]... FILE...}. Each FILE is loaded in
 * a fresh manager; imports resolve only through the given mappings (a missing import is an
 * error). A file fails when it does not parse, when triples were left unparsed or
 * declarations had to be guessed, or when its imports closure violates OWL 2 DL. Exits 0
 * only when every file passes.
 */
public final class DlProfileCheck {
    private DlProfileCheck() {}

    public static void main(String[] args) {
        List<String[]> mappings = new ArrayList<>();
        List<String> files = new ArrayList<>();
        for (int i = 0; i < args.length; i++) {
            if (args[i].equals("--map") && i + 1 < args.length) {
                mappings.add(args[++i].split("=", 2));
            } else {
                files.add(args[i]);
            }
        }
        if (files.isEmpty()) {
            System.out.println("usage: DlProfileCheck [--map IRI=FILE]... FILE...");
            System.exit(2);
        }
        int failed = 0;
        for (String file : files) {
            if (!check(file, mappings)) {
                failed++;
            }
        }
        System.exit(failed == 0 ? 0 : 1);
    }

    private static boolean check(String file, List<String[]> mappings) {
        OWLOntologyManager manager = OWLManager.createOWLOntologyManager();
        for (String[] mapping : mappings) {
            manager.getIRIMappers().add(
                    new SimpleIRIMapper(IRI.create(mapping[0]), IRI.create(new File(mapping[1]))));
        }
        OWLOntologyLoaderConfiguration config = manager.getOntologyLoaderConfiguration()
                .setMissingImportHandlingStrategy(MissingImportHandlingStrategy.THROW_EXCEPTION);
        OWLOntology ontology;
        try {
            ontology = manager.loadOntologyFromOntologyDocument(
                    new FileDocumentSource(new File(file)), config);
        } catch (Exception e) {
            System.out.println("PARSE ERROR " + file + ": " + e);
            return false;
        }
        boolean ok = true;
        for (OWLOntology loaded : manager.ontologies().collect(Collectors.toList())) {
            OWLDocumentFormat format = manager.getOntologyFormat(loaded);
            if (format == null || !format.getOntologyLoaderMetaData().isPresent()) {
                continue;
            }
            OWLOntologyLoaderMetaData meta = format.getOntologyLoaderMetaData().get();
            List<RDFTriple> unparsed = meta.getUnparsedTriples().collect(Collectors.toList());
            for (RDFTriple triple : unparsed) {
                System.out.println("UNPARSED " + file + ": " + triple);
                ok = false;
            }
            if (!meta.getGuessedDeclarations().isEmpty()) {
                System.out.println("GUESSED DECLARATIONS " + file + ": " + meta.getGuessedDeclarations());
                ok = false;
            }
        }
        OWLProfileReport report = new OWL2DLProfile().checkOntology(ontology);
        for (OWLProfileViolation violation : report.getViolations()) {
            System.out.println("VIOLATION " + file + ": " + violation);
            ok = false;
        }
        System.out.println((ok ? "OK " : "FAIL ") + file + ": "
                + ontology.getAxiomCount() + " axioms, imports closure of "
                + manager.ontologies().count() + " ontologies");
        return ok;
    }
}
